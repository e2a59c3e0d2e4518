#!/usr/bin/env bash
# Sets up a fresh Debian machine and runs every test upe has:
#   gcc build (native ISA) + ctest, clang build + ctest, ASan+UBSan build + ctest,
#   scalar reference kernels forced + ctest, AVX2 build + ctest, AArch64 NEON build + ctest under qemu,
#   upe-retarget's .glb output through the Khronos glTF-Validator (node + npm gltf-validator),
#   libFuzzer harnesses, the three ways to consume the library, Python tests, clang-format check.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
jobs=$(nproc)
bash scripts/install_deps.sh

stage() { printf '\n==== %s ====\n' "$*"; }

build_and_test() {  # name, then extra cmake arguments
  local name=$1
  shift
  stage "$name"
  cmake -S . -B "build-ci/$name" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUPE_BUILD_BENCHMARKS=OFF -DUPE_BUILD_EXAMPLES=ON "$@" >/dev/null
  cmake --build "build-ci/$name" -j"$jobs"
  ctest --test-dir "build-ci/$name" -j"$jobs" --output-on-failure
}

build_and_test gcc-native

stage "glTF-Validator: upe-retarget's .glb onto every humanoid in tests/data/gltf (0 errors, nothing lost)"
# Khronos glTF-Validator from npm, installed once into the build area (reused when present).
gltf_validator_version=2.0.0-dev.3.10
if [ ! -f build-ci/npm/node_modules/gltf-validator/package.json ]; then
  npm install --prefix build-ci/npm --no-audit --no-fund --silent "gltf-validator@$gltf_validator_version" >/dev/null
fi
mkdir -p build-ci/gltf-validator
# iP_greenman is not in the list: its skin has no elbows or ankles (hand_L hangs off the body), so it does not map.
for rig in CesiumMan RiggedFigure Quaternius_Robot Quaternius_Wizard Stamenov_girl; do
  map=()  # tests/data/maps/<rig>.map: the joints the name rules do not find yet
  [ -f "tests/data/maps/$rig.map" ] && map=(--map-file "tests/data/maps/$rig.map")
  build-ci/gcc-native/examples/upe-retarget examples/data/cmu_mb_walk_02_01.bvh --start 1 --step 4 --frames 30 \
    --to "tests/data/gltf/$rig.glb" "${map[@]}" --models models -o "build-ci/gltf-validator/$rig.glb" >/dev/null
  NODE_PATH="$root/build-ci/npm/node_modules" node tests/gltf_validate.js "build-ci/gltf-validator/$rig.glb" \
    --same-as "tests/data/gltf/$rig.glb"
done
# write_gltf_animation onto a joint with a matrix (RiggedSimple's root), written by upe_tests (test_gltf_hostile.cpp).
NODE_PATH="$root/build-ci/npm/node_modules" node tests/gltf_validate.js \
  build-ci/gcc-native/tests/gltf_writer_matrix_joint.glb --same-as tests/data/gltf/RiggedSimple.glb
build_and_test clang -DCMAKE_CXX_COMPILER=clang++
build_and_test asan-ubsan -DUPE_SANITIZE=address,undefined -DCMAKE_BUILD_TYPE=Debug
build_and_test scalar -DUPE_FORCE_SCALAR=ON
build_and_test avx2 "-DUPE_ARCH_FLAGS=-mavx2 -mfma -mf16c"
stage "thread sanitizer: one model shared by several threads"
cmake -S . -B build-ci/tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUPE_SANITIZE=thread -DUPE_BUILD_BENCHMARKS=OFF -DUPE_BUILD_EXAMPLES=OFF >/dev/null
cmake --build build-ci/tsan -j"$jobs" --target upe_tests
ctest --test-dir build-ci/tsan -R "threads" --output-on-failure
# AArch64 with the NEON kernels, cross-compiled and run under qemu-user
# (tinygltf has no arm64 build here, so the glTF FK tests are skipped in this stage only).
build_and_test aarch64-neon -DCMAKE_TOOLCHAIN_FILE=cmake/aarch64-linux-gnu.cmake -DUPE_ARCH_FLAGS= -DUPE_BUILD_EXAMPLES=OFF

stage "fuzzing: libFuzzer + ASan + UBSan, ${UPE_FUZZ_SECONDS:-60} s per harness"
cmake -S . -B build-ci/fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUPE_BUILD_FUZZERS=ON \
  -DUPE_BUILD_TESTS=OFF -DUPE_BUILD_BENCHMARKS=OFF -DUPE_BUILD_EXAMPLES=OFF >/dev/null
cmake --build build-ci/fuzz -j"$jobs" --target fuzz_weights fuzz_bvh fuzz_asf_amc fuzz_skeleton fuzz_gltf
# Seeds are the test fixtures; an ASF/AMC seed is "ASF \0 AMC" (see fuzz/fuzz_asf_amc.cpp).
mkdir -p build-ci/fuzz/seeds-asf_amc
for pair in "01.asf 01_01_f600-618.amc" "131-dance.asf 131_04-dance_f100-119.amc"; do
  set -- $pair
  { cat "tests/data/asf_amc/$1"; printf '\0'; cat "tests/data/asf_amc/$2"; } >"build-ci/fuzz/seeds-asf_amc/$1.seed"
done
# glTF seeds: the small rigs (the large Quaternius files only slow every execution down).
mkdir -p build-ci/fuzz/seeds-gltf
cp tests/data/gltf/{RiggedSimple,RiggedFigure,Stamenov_girl,iP_greenman}.glb build-ci/fuzz/seeds-gltf/
declare -A seeds=([weights]="$root/tests/data/weights" [bvh]="$root/tests/data/bvh"
                  [asf_amc]="$root/build-ci/fuzz/seeds-asf_amc" [skeleton]="$root/fuzz/seeds/skeleton"
                  [gltf]="$root/build-ci/fuzz/seeds-gltf")
for harness in weights bvh asf_amc skeleton gltf; do
  # New inputs go to a scratch folder; seeds and regressions are only read.
  # A crash leaves crash-* in build-ci/fuzz and fails here: add it to fuzz/regressions/$harness.
  dirs=("${seeds[$harness]}")
  [ -d "fuzz/regressions/$harness" ] && dirs+=("$root/fuzz/regressions/$harness")
  mkdir -p "build-ci/fuzz/found-$harness"
  (cd build-ci/fuzz && fuzz/fuzz_$harness -max_total_time="${UPE_FUZZ_SECONDS:-60}" -print_final_stats=1 \
    "found-$harness" "${dirs[@]}" 2>&1 | grep -E "^stat::number_of_executed_units|DONE|ERROR|SUMMARY")
done

stage "benchmarks build"
cmake -S . -B build-ci/bench -DCMAKE_BUILD_TYPE=Release -DUPE_BUILD_TESTS=OFF >/dev/null
cmake --build build-ci/bench -j"$jobs" --target upe_bench

stage "consumers: find_package after install, add_subdirectory, plain -I"
rm -rf build-ci/install
cmake --install build-ci/gcc-native --prefix build-ci/install >/dev/null
cmake -S tests/consumer -B build-ci/consumer-installed -DCMAKE_PREFIX_PATH="$root/build-ci/install" >/dev/null
cmake --build build-ci/consumer-installed && build-ci/consumer-installed/consumer
cmake -S tests/consumer -B build-ci/consumer-subdir -DUPE_CONSUMER_MODE=add_subdirectory >/dev/null
cmake --build build-ci/consumer-subdir && build-ci/consumer-subdir/consumer
g++ -std=c++17 -O2 -march=native -Wall -Wextra -Werror -I include tests/consumer/main.cpp -o build-ci/consumer-plain
build-ci/consumer-plain

stage "python tests"
python_dirs=(weights_format)
[ -d training/tests ] && python_dirs+=(training/tests)
/usr/bin/python3 -m pytest -q "${python_dirs[@]}"

stage "clang-format"
files=$(git ls-files '*.hpp' '*.cpp' '*.h')
clang-format --dry-run --Werror $files

stage "all tests passed"
