#!/usr/bin/env bash
# Installs what upe's build, tests, benchmarks and training need (Debian packages only).
set -euo pipefail
packages=(cmake g++ clang libclang-rt-14-dev clang-format libglm-dev doctest-dev libtinygltf-dev libbenchmark-dev libeigen3-dev
          g++-aarch64-linux-gnu qemu-user
          python3-numpy python3-pytest python3-torch python3-tqdm python3-matplotlib libopenblas0-pthread)
# node + npm run the Khronos glTF-Validator (npm gltf-validator, installed by test_all.sh into build-ci/npm).
# Checked as commands: a node from elsewhere (e.g. NodeSource, which bundles npm) is used as it is.
command -v node >/dev/null && command -v npm >/dev/null || packages+=(nodejs npm)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
fi
