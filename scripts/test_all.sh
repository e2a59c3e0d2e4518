#!/usr/bin/env bash
# Sets up a fresh Debian machine and runs every test upe has:
#   gcc build (native ISA) + ctest, clang build + ctest, ASan+UBSan build + ctest,
#   scalar reference kernels forced + ctest, AVX2 build + ctest, AArch64 NEON build + ctest under qemu,
#   the three ways to consume the library, Python tests, clang-format check.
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
cmake --build build-ci/fuzz -j"$jobs" --target fuzz_weights fuzz_bvh fuzz_asf_amc fuzz_skeleton
# Seeds are the test fixtures; an ASF/AMC seed is "ASF \0 AMC" (see fuzz/fuzz_asf_amc.cpp).
mkdir -p build-ci/fuzz/seeds-asf_amc
for pair in "01.asf 01_01_f600-618.amc" "131-dance.asf 131_04-dance_f100-119.amc"; do
  set -- $pair
  { cat "tests/data/asf_amc/$1"; printf '\0'; cat "tests/data/asf_amc/$2"; } >"build-ci/fuzz/seeds-asf_amc/$1.seed"
done
declare -A seeds=([weights]="$root/tests/data/weights" [bvh]="$root/tests/data/bvh"
                  [asf_amc]="$root/build-ci/fuzz/seeds-asf_amc" [skeleton]="$root/fuzz/seeds/skeleton")
for harness in weights bvh asf_amc skeleton; do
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
