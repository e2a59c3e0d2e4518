#!/usr/bin/env bash
# The main job on a fresh Debian machine: install, build, retarget a shipped CMU take.
#
#   1. a held-out CMU walk (examples/data/cmu_mb_walk_02_01.bvh, Motionbuilder-friendly skeleton,
#      38 joints, 120 Hz; played at 30 Hz) onto the rigged glTF character tests/data/gltf/CesiumMan.glb
#      through its own module (models/CesiumMan_bf16.upew, matched to the skin by names and bind pose;
#      no map file) -> an animated .glb;
#   2. the same take onto tests/data/gltf/Stamenov_girl.glb, another rig with other joint names, also
#      with no map file -> .glb;
#   3. the same take onto another BVH skeleton (tests/data/bvh/m21_walk.bvh's 26-joint rig, through its
#      module) -> .bvh in that file's own units and axes;
#   each prints the per-stage time per frame and writes a PNG contact sheet (source and target
#   skeletons side by side over six frames).
#
# Models: models/ (core + topology modules, see models/README.md). Outputs: build-demo/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
cmake -S . -B build-demo -DCMAKE_BUILD_TYPE=Release -DUPE_BUILD_TESTS=OFF -DUPE_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build build-demo -j"$(nproc)" --target upe_retarget
if ! ls models/core*.upew >/dev/null 2>&1; then
  echo "demo: models/ has no core file yet (training/train_all.sh exports it; see models/README.md)" >&2
  exit 1
fi
out=build-demo/demo
mkdir -p "$out"
src=examples/data/cmu_mb_walk_02_01.bvh
bin=build-demo/examples/upe-retarget
# Frame 0 of the take is a synthetic T-pose: start at 1; every 4th frame = 30 Hz.
echo "== 1. $src -> CesiumMan (glTF, its own module)"
"$bin" "$src" --start 1 --step 4 --to tests/data/gltf/CesiumMan.glb \
  -o "$out/walk_on_cesiumman.glb" --sheet "$out/walk_on_cesiumman.png"
echo
echo "== 2. $src -> Stamenov girl (glTF, no map file)"
"$bin" "$src" --start 1 --step 4 --to tests/data/gltf/Stamenov_girl.glb \
  -o "$out/walk_on_girl.glb" --sheet "$out/walk_on_girl.png"
echo
echo "== 3. $src -> m21 (BVH)"
"$bin" "$src" --start 1 --step 4 --to tests/data/bvh/m21_walk.bvh \
  -o "$out/walk_on_m21.bvh" --sheet "$out/walk_on_m21.png"
echo
echo "contact sheets: $out/walk_on_cesiumman.png $out/walk_on_girl.png $out/walk_on_m21.png"
