#!/usr/bin/env bash
# checks that every tracked C++ file (*.cc, *.h) is formatted as .clang-format says; lists the
# files that are not and exits 1. `deploy/check-format.sh --fix` formats them in place.
# CI runs it (.ci/run); clang-format comes from deploy/install-deps.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null || { echo "check-format: clang-format is not installed (deploy/install-deps.sh)" >&2; exit 2; }
mapfile -t files < <(git ls-files '*.cc' '*.h')
if [ "${1:-}" = --fix ]; then
  clang-format -i "${files[@]}"
  exit 0
fi
[ $# -eq 0 ] || { echo "check-format: unknown argument '$1' (--fix formats in place)" >&2; exit 2; }
bad=()
for f in "${files[@]}"; do
  clang-format --dry-run --Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if ((${#bad[@]})); then
  printf 'check-format: not in .clang-format style (deploy/check-format.sh --fix):\n' >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files in style"
