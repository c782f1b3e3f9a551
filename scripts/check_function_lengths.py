#!/usr/bin/python3
"""Fails when a C++ function of the package is longer than the limit (80 lines, from its
signature to its closing brace) and is not a declarative table.

Tables are the config field tables (functions named ...Fields) and what TABLES lists: data
written as code, one entry per line, which reads best in one piece. Everything else is cut at
its seams (docs/MAPPING_PIPELINE.md). Usage: check_function_lengths.py SOURCE_DIR [LIMIT]
(prints every function over the limit, longest first; exit status 1 if there is one).
"""
import os
import re
import sys

TABLES = set()


def strip(text):
    out = []; i = 0; n = len(text)
    while i < n:
        c = text[i]
        if text.startswith('//', i):
            j = text.find('\n', i); j = n if j < 0 else j
            out.append(' ' * (j - i)); i = j
        elif text.startswith('/*', i):
            j = text.find('*/', i + 2); j = n if j < 0 else j + 2
            out.append(re.sub(r'[^\n]', ' ', text[i:j])); i = j
        elif text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            end = text.find(')' + m.group(1) + '"', i) + len(m.group(1)) + 2
            out.append(re.sub(r'[^\n]', ' ', text[i:end])); i = end
        elif c in '"\'':
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == '\\' else 1
            out.append(c + ' ' * (j - i - 1) + c); i = j + 1
        else:
            out.append(c); i += 1
    return ''.join(out)

KEYS = re.compile(r'\b(namespace|struct|class|enum|union|extern)\b')
def functions(path):
    """(lines, path, first line, name) of every function defined in `path`."""
    text = strip(open(path, encoding='utf-8', errors='replace').read())
    stack = []  # (kind, start_offset, name)
    last = 0
    res = []
    for i, c in enumerate(text):
        if c == '{':
            head = text[last:i]
            inside_fn = any(k == 'fn' for k, _, _ in stack)
            kind = 'block'
            if not inside_fn and '(' in head and not KEYS.search(head.split('(')[0]) and not re.search(r'=\s*$', head.strip()):
                kind = 'fn'
            elif not inside_fn and KEYS.search(head):
                kind = 'scope'
            name = ''
            if kind == 'fn':
                m = re.search(r'([~\w:<>]+)\s*\(', head)
                name = m.group(1) if m else '?'
                start = last + len(head) - len(head.lstrip())
            else:
                start = i
            stack.append((kind, start, name))
            last = i + 1
        elif c == '}':
            if stack:
                kind, start, name = stack.pop()
                if kind == 'fn':
                    l0 = text.count('\n', 0, start) + 1; l1 = text.count('\n', 0, i) + 1
                    res.append((l1 - l0 + 1, path, l0, name))
            last = i + 1
        elif c == ';':
            last = i + 1
    return res



def main():
    if len(sys.argv) not in (2, 3):
        print(__doc__.strip(), file=sys.stderr)
        return 2
    root = sys.argv[1]
    limit = int(sys.argv[2]) if len(sys.argv) == 3 else 80
    found = []
    for top in ("src", "include"):
        for base, _, files in os.walk(os.path.join(root, top)):
            for f in sorted(files):
                if f.endswith((".cpp", ".h", ".cc", ".hpp")):
                    found += functions(os.path.join(base, f))
    long = [(n, p, l, name) for n, p, l, name in found
            if n > limit and not name.endswith("Fields") and name not in TABLES]
    for n, p, l, name in sorted(long, reverse=True):
        print("%4d lines  %s:%d  %s" % (n, os.path.relpath(p, root), l, name))
    if long:
        print("%d function(s) over %d lines: cut them at their seams (named helpers), or add a "
              "declarative table to TABLES in %s" % (len(long), limit, sys.argv[0]))
        return 1
    print("function lengths: %d functions, none over %d lines (tables aside)" % (len(found), limit))
    return 0


if __name__ == "__main__":
    sys.exit(main())
