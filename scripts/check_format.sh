#!/usr/bin/env bash
# Fails if a C++ file of the package (include/, src/, test/, fuzz/) differs from what
# clang-format makes of it with the repository's .clang-format (Google style, 100 columns).
# Fix with: clang-format -i FILE (or the list this prints).
set -euo pipefail
root=${1:-$(cd "$(dirname "$0")/.." && pwd)}
cd "$root"
formatter=${CLANG_FORMAT:-$(command -v clang-format || command -v clang-format-14 || true)}
if [ -z "$formatter" ]; then
  echo "clang-format is not installed: sudo apt-get install clang-format (scripts/setup.sh does)"
  exit 1
fi
mapfile -t files < <(find include src test fuzz \( -name '*.h' -o -name '*.hpp' -o -name '*.cpp' \) \
  -not -path 'fuzz/corpus/*' | sort)
bad=()
for f in "${files[@]}"; do
  "$formatter" --dry-run --Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  echo "${#bad[@]} of ${#files[@]} files are not formatted with .clang-format ($("$formatter" --version)):"
  printf '  %s\n' "${bad[@]}"
  echo "fix: clang-format -i ${bad[*]}"
  exit 1
fi
echo "format: ${#files[@]} files match .clang-format"
