#!/usr/bin/env bash
# builds mcil if needed and runs the main job on embedded defaults (`mcil run`); extra args go to it.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x build/mcil ]; then
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build build -j"$(nproc)"
fi
exec build/mcil run "$@"
