#!/usr/bin/env bash
# The whole test suite from scratch: install packages, configure a fresh build, build, run CTest.
#   scripts/test.sh [build-folder]      (default: build-test; HS_SANITIZE=ON in the env for ASan/UBSan)
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build-test}"
scripts/install_deps.sh
rm -rf "$build"
# A unity build (8 sources a translation unit): the shared headers (Eigen, nlohmann/json, PCL,
# CGAL, OpenCV) are parsed and instantiated once per batch instead of once per file, a third
# less compile time from scratch (docs/BENCHMARKS.md, "Build and test suite"). Developers' incremental builds
# can leave it off.
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DHS_SANITIZE="${HS_SANITIZE:-OFF}" \
  -DCMAKE_UNITY_BUILD=ON -DCMAKE_UNITY_BUILD_BATCH_SIZE=8
cmake --build "$build" --parallel "$(nproc)"
ctest --test-dir "$build" --output-on-failure --parallel "$(nproc)" --timeout 1200
