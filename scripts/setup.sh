#!/usr/bin/env bash
# fpc setup: installs every Debian package the project needs (only those missing), then
# configures and builds. The package list below is the project's one dependency list;
# docs/design.md names it. Usage: scripts/setup.sh [--no-build] [--build-dir DIR] [--type TYPE]
set -euo pipefail

PACKAGES=(
  # toolchain
  build-essential cmake ninja-build ccache pkg-config clang-format
  # learning (libtorch, CPU) and a fast BLAS for it
  libtorch-dev libopenblas0-openmp
  # physics and headless rendering
  libmujoco-dev libqhull-dev libosmesa6-dev
  # data: tf.Example protobuf, images, HDF5, video
  libprotobuf-dev protobuf-compiler libjpeg62-turbo-dev libpng-dev libstb-dev libhdf5-dev
  libavformat-dev libavcodec-dev libswscale-dev libavutil-dev
  # JSON, command line, logging
  nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev
  # serving and remote policies
  libcpp-httplib-dev libwebsocketpp-dev libasio-dev libmsgpack-cxx-dev libssl-dev zlib1g-dev
  # tests and benchmarks; headless Chromium renders the eval report in a test
  libgtest-dev libgmock-dev libbenchmark-dev chromium
  # Debian's python for cross-checks and TorchScript export tests
  python3 python3-numpy python3-torch python3-h5py python3-protobuf python3-crc32c
  # the real peers' Python code in tests (../shared/peers: openpi's client and server, json_numpy,
  # OpenVLA's and CogACT's REST protocols): msgpack, PIL, and the web stacks their servers use
  python3-msgpack python3-pil python3-flask python3-fastapi python3-uvicorn python3-requests
  # the official OpenAI Python SDK (../shared/peers/openai-python) against fpc serve-supervisor
  python3-httpx python3-pydantic python3-anyio python3-distro python3-sniffio python3-tqdm
  # the Python module (import fpc) and its tests
  pybind11-dev python3-dev python3-pytest
  # libFuzzer targets (scripts/fuzz.sh): clang with its sanitizer and fuzzer runtimes
  clang libclang-rt-14-dev
  # a one-node Slurm cluster for the tests of scripts/slurm (tests/slurm_test.py starts it)
  slurmctld slurmd slurm-client munge
)

build_dir=build
build_type=Release
do_build=1
while [ $# -gt 0 ]; do
  case "$1" in
    --no-build) do_build=0 ;;
    --build-dir) build_dir="$2"; shift ;;
    --type) build_type="$2"; shift ;;
    *) echo "setup.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
  shift
done

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${#missing[@]} missing Debian packages: ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

[ "$do_build" -eq 1 ] || exit 0
cd "$(dirname "$0")/.."
if [ ! -f "$build_dir/build.ninja" ]; then
  cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type"
fi
cmake --build "$build_dir" -j"$(nproc)"
