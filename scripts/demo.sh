#!/usr/bin/env bash
# The main job on a fresh Debian machine: install, build, run the demo on shipped data.
# Until the retargeting demo (issue 4) exists this is the runtime-core example:
# BVH -> FK -> MLP from a weights file.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DUPE_BUILD_TESTS=OFF -DUPE_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-demo -j"$(nproc)" --target upe_fk_mlp_demo
build-demo/examples/upe_fk_mlp_demo tests/data/bvh/mb2010_01_01.bvh tests/data/weights/mlp_f32.upew
build-demo/examples/upe_fk_mlp_demo tests/data/bvh/fair1_dab.bvh tests/data/weights/mlp_bf16.upew
