#!/usr/bin/env bash
# Builds burdencal (Release) and runs the whole Catch2 suite: unit, CLI, real-media and accuracy
# tests (tags [unit] [cli] [real] [accuracy] [physics] [calib] [mpi] [liggghts]). Extra arguments go to the test binary.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j2
build/tests/burdencal_tests "${@:-~[slow]}"
