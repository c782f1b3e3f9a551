#!/usr/bin/python3
"""Checks that every module of the package includes only the modules below it.

The modules, lowest first (docs/MAPPING_PIPELINE.md, "Where the code is"): a header under
include/adaptive_mvs/<module>/ or a source under src/<module>/ may include
"adaptive_mvs/<other>/..." only when <other> comes earlier in LAYERS (or is <module> itself).
src/tools and src/ros/tools (the amvs program) and test/ may include any module.

Usage: check_layers.py SOURCE_DIR   (exit status 1 and one line per wrong-way include)
"""
import pathlib
import re
import sys

LAYERS = ["common", "geometry", "data", "synthetic", "fusion", "eval", "model", "loss", "learn",
          "pipeline", "ros"]
INCLUDE = re.compile(r'^\s*#\s*include\s*"adaptive_mvs/([a-z_]+)/([^"]+)"')


def module_files(root, module):
    for base in (root / "include" / "adaptive_mvs" / module, root / "src" / module):
        if not base.is_dir():
            continue
        for path in sorted(base.rglob("*")):
            if path.suffix not in (".h", ".hpp", ".cpp", ".cc"):
                continue
            # The amvs program's bag commands live under src/ros/tools: a tool, not the adapter.
            if module == "ros" and "tools" in path.relative_to(base).parts:
                continue
            yield path


def main():
    if len(sys.argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    root = pathlib.Path(sys.argv[1]).resolve()
    layer_of = {m: i for i, m in enumerate(LAYERS)}
    present = {p.name for p in (root / "include" / "adaptive_mvs").iterdir() if p.is_dir()}
    unknown = sorted(present - set(LAYERS))
    problems = []
    if unknown:
        problems.append("include/adaptive_mvs/ has module folder(s) not in the layer list of "
                        "scripts/check_layers.py: " + ", ".join(unknown) +
                        " (add each where it belongs, and to docs/MAPPING_PIPELINE.md)")
    checked = 0
    for module in LAYERS:
        for path in module_files(root, module):
            checked += 1
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                other = m.group(1)
                if other not in layer_of:
                    problems.append(f"{path.relative_to(root)}:{number}: includes "
                                    f"adaptive_mvs/{other}/, a module not in the layer list")
                elif layer_of[other] > layer_of[module]:
                    problems.append(
                        f"{path.relative_to(root)}:{number}: {module}/ includes "
                        f"adaptive_mvs/{other}/{m.group(2)}, a layer above it (order: "
                        f"{' < '.join(LAYERS)}); move the code to the lower module or invert "
                        f"the dependency")
    for p in problems:
        print(p)
    print(f"check_layers: {checked} files, {len(problems)} wrong-way include(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
