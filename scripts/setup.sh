#!/usr/bin/env bash
# fpc setup, in three sizes (each installs only what is missing, and may be rerun):
#   scripts/setup.sh            the main job (`build/fpc demo`, gen-data, train, eval, serve): the
#                               Debian packages that build fpc, DuckDB's C library (LeRobot), the build
#   scripts/setup.sh --libero   and `python -m fpc.libero`: .venv with LIBERO (requirements.txt up to
#                               its lerobot section; no torch) and Mesa's EGL
#   scripts/setup.sh --simpler  and `python -m fpc.simpler`: .venv-simpler with SAPIEN 2.2.2 and what
#                               SIMPLER imports (requirements-simpler.txt, 1.1 GB), SimplerEnv and
#                               ManiSkill2_real2sim from $FPC_PEERS/simpler, a CPU Vulkan driver
#                               (SwiftShader, in Debian's chromium) and the loader; the build makes fpc's
#                               Vulkan layer (src/simpler)
#   scripts/setup.sh --all      and everything the tests run against (scripts/test.sh): the test
#                               packages, all of requirements.txt (the lerobot library and PyPI's torch,
#                               a CUDA build of 5.5 GB), tests/node's npm packages, --libero and --simpler
# .venv is made from Debian's /usr/bin/python3 without its site packages, from requirements.txt
# (pinned; a section is remade only when its lines change). The package lists below and
# requirements.txt are the project's dependency lists; docs/design.md names them.
# Usage: scripts/setup.sh [--libero] [--simpler] [--all] [--no-build] [--build-dir DIR] [--type TYPE]
set -euo pipefail

# What builds fpc and runs its main job.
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
  # the Python module (import fpc), built with the rest
  python3 python3-dev pybind11-dev python3-numpy
)
# python -m fpc.libero: LIBERO (robosuite, in .venv) renders headless through Mesa: EGL, or OSMesa.
LIBERO_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri python3-venv)
# python -m fpc.simpler: SAPIEN renders through Vulkan: the loader, the headers fpc's layer is built
# with, and SwiftShader, the CPU driver Debian ships in chromium (/usr/lib/chromium/libvk_swiftshader.so).
SIMPLER_PACKAGES=(libvulkan1 libvulkan-dev chromium python3-venv)
# What only the tests use (--all also builds the tests and benchmarks).
TEST_PACKAGES=(
  # their frameworks
  libgtest-dev libgmock-dev libbenchmark-dev
  # headless Chromium renders the eval report in a test
  chromium
  # Debian's python for cross-checks and TorchScript export tests
  python3-torch python3-h5py python3-protobuf python3-crc32c python3-msgpack python3-pil python3-pytest
  # libFuzzer targets (scripts/fuzz.sh): clang with its sanitizer and fuzzer runtimes
  clang libclang-rt-14-dev
  # a one-node Slurm cluster for the tests of scripts/slurm (tests/slurm_test.py starts it)
  slurmctld slurmd slurm-client munge
)

build_dir=build
build_type=Release
do_build=1
size=main
simpler=0
while [ $# -gt 0 ]; do
  case "$1" in
    --libero) [ "$size" = all ] || size=libero ;;
    --simpler) simpler=1 ;;
    --all) size=all; simpler=1 ;;
    --no-build) do_build=0 ;;
    --build-dir) build_dir="$2"; shift ;;
    --type) build_type="$2"; shift ;;
    *) echo "setup.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
  shift
done

[ "$size" = main ] || PACKAGES+=("${LIBERO_PACKAGES[@]}")
[ "$size" != all ] || PACKAGES+=("${TEST_PACKAGES[@]}")
[ "$simpler" = 0 ] || PACKAGES+=("${SIMPLER_PACKAGES[@]}")
# Node.js and npm (DuckDB comes from npm; the OpenAI Node SDK test): Debian's, unless there already.
command -v npm >/dev/null 2>&1 || PACKAGES+=(nodejs npm)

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

cd "$(dirname "$0")/.."
# .venv: Debian's python without its site packages, and requirements.txt (pinned), as users install
# the peers: its lines before "# setup.sh --all:" for --libero, all of them for --all. Each part's
# hash is kept in .venv; a changed first part remakes .venv from scratch, a changed second part is
# installed on top. Lines "# pip-no-deps: NAME==VERSION" are installed without their dependencies.
venv_part() {  # venv_part first|second: that part of requirements.txt
  awk -v want="$1" '/^# setup.sh --all:/ { second = 1 } (want == "second") == (second == 1) { print }' requirements.txt
}
venv_install() {  # venv_install FILE
  .venv/bin/python -m pip install --disable-pip-version-check --no-input -q -r "$1"
  local no_deps
  no_deps="$(sed -n 's/^# pip-no-deps: *//p' "$1")"
  if [ -n "$no_deps" ]; then
    # shellcheck disable=SC2086
    .venv/bin/python -m pip install --disable-pip-version-check --no-input -q --no-deps $no_deps
  fi
}
if [ "$size" != main ]; then
  first="$(venv_part first | sha256sum | cut -d' ' -f1)"
  if [ ! -x .venv/bin/python ] || [ "$(cat .venv/requirements.sha256 2>/dev/null)" != "$first" ]; then
    echo "setup: making .venv from requirements.txt (LIBERO and the peers: 2.2 GB)"
    /usr/bin/python3 -m venv --clear .venv
    venv_part first > .venv/requirements.first.txt
    venv_install .venv/requirements.first.txt
    echo "$first" > .venv/requirements.sha256
  fi
  second="$(venv_part second | sha256sum | cut -d' ' -f1)"
  if [ "$size" = all ] && [ "$(cat .venv/requirements-all.sha256 2>/dev/null)" != "$second" ]; then
    echo "setup: .venv += requirements.txt's --all part (the lerobot library, PyPI's torch: about 5.5 GB)"
    venv_part second > .venv/requirements.second.txt
    venv_install .venv/requirements.second.txt
    echo "$second" > .venv/requirements-all.sha256
  fi
  # .venv's python finds fpc's package in the build without PYTHONPATH (.venv/bin/python -m
  # fpc.libero): a .pth file naming BUILD_DIR/python. PYTHONPATH still comes first, so a test's
  # own build (build-asan/python) wins.
  site="$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  realpath -m "$build_dir/python" > "$site/fpc-build.pth"
fi
# .venv-simpler: SIMPLER's own environment (requirements-simpler.txt says why it is apart), remade
# when that file changes. SimplerEnv and ManiSkill2_real2sim are on no registry: a .pth file names
# their folders under $FPC_PEERS (else ../shared/peers), as an editable install would without
# writing into them; their data stays there (ManiSkill2_real2sim finds data/ beside its package).
if [ "$simpler" = 1 ]; then
  want="$(sha256sum requirements-simpler.txt | cut -d' ' -f1)"
  if [ ! -x .venv-simpler/bin/python ] || [ "$(cat .venv-simpler/requirements.sha256 2>/dev/null)" != "$want" ]; then
    echo "setup: making .venv-simpler from requirements-simpler.txt (SIMPLER: 1.1 GB)"
    /usr/bin/python3 -m venv --clear .venv-simpler
    .venv-simpler/bin/python -m pip install --disable-pip-version-check --no-input -q -r requirements-simpler.txt
    echo "$want" > .venv-simpler/requirements.sha256
  fi
  site="$(.venv-simpler/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  realpath -m "$build_dir/python" > "$site/fpc-build.pth"
  peers="$(realpath -m "${FPC_PEERS:-../shared/peers}")"
  if [ -d "$peers/simpler/SimplerEnv/simpler_env" ] && [ -d "$peers/simpler/ManiSkill2_real2sim/mani_skill2_real2sim" ]; then
    printf '%s\n' "$peers/simpler/ManiSkill2_real2sim" "$peers/simpler/SimplerEnv" > "$site/simpler-peers.pth"
  else
    rm -f "$site/simpler-peers.pth"
    echo "setup: no SimplerEnv and ManiSkill2_real2sim under $peers/simpler (on no registry: set FPC_PEERS);" \
      "python -m fpc.simpler will say so" >&2
  fi
fi
# tests/node: npm's openai package, at the version tests/node/package-lock.json pins.
want="$(sha256sum tests/node/package-lock.json | cut -d' ' -f1)"
if [ "$size" = all ] && [ "$(cat tests/node/node_modules/.lock.sha256 2>/dev/null)" != "$want" ]; then
  echo "setup: npm ci in tests/node"
  npm ci --prefix tests/node --no-audit --no-fund --loglevel=error
  echo "$want" > tests/node/node_modules/.lock.sha256
fi

# deps/duckdb: DuckDB's C library, which the LeRobot module reads parquet with: libduckdb.so from
# npm's @duckdb/node-bindings-linux-x64 (deps/duckdb/package-lock.json pins it), and duckdb.h of
# the same release from npm's duckdb package, checked against the integrity pinned here.
want="$(sha256sum deps/duckdb/package-lock.json | cut -d' ' -f1)"
if [ "$(cat deps/duckdb/node_modules/.lock.sha256 2>/dev/null)" != "$want" ]; then
  echo "setup: npm ci in deps/duckdb"
  npm ci --prefix deps/duckdb --no-audit --no-fund --loglevel=error
  echo "$want" > deps/duckdb/node_modules/.lock.sha256
fi
duckdb_h=duckdb@1.4.4
duckdb_h_integrity="sha512-hEJJ5hyVF0VLj3dmOLpsWrQR0b3d4Ykqtygm6iUXjHJDDnSqg/USKxcb5qvNrOhFYPgktayU6dXCtgPqcmmpog=="
if [ "$(cat deps/duckdb/include/.integrity 2>/dev/null)" != "$duckdb_h_integrity" ]; then
  echo "setup: duckdb.h from npm's $duckdb_h"
  tmp="$(mktemp -d)"
  (cd "$tmp" && npm pack "$duckdb_h" --silent >/dev/null)
  got="sha512-$(openssl dgst -sha512 -binary "$tmp"/duckdb-*.tgz | base64 -w0)"
  if [ "$got" != "$duckdb_h_integrity" ]; then
    echo "setup: npm's $duckdb_h has integrity $got, expected $duckdb_h_integrity" >&2
    exit 1
  fi
  mkdir -p deps/duckdb/include
  tar xzf "$tmp"/duckdb-*.tgz -O package/src/duckdb/src/include/duckdb.h > deps/duckdb/include/duckdb.h.tmp
  mv deps/duckdb/include/duckdb.h.tmp deps/duckdb/include/duckdb.h
  echo "$duckdb_h_integrity" > deps/duckdb/include/.integrity
  rm -rf "$tmp"
fi

[ "$do_build" -eq 1 ] || exit 0
# Paths under the checkout hash relative, so a fresh clone, build-asan/ and pip_install_test's
# build-pip-TAG/ (all at build/'s depth) reuse the compiler cache.
export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
# The main job's build leaves the tests and benchmarks out; --all builds
# them, into a build directory made without them too.
tests=OFF
[ "$size" != all ] || tests=ON
if [ ! -f "$build_dir/build.ninja" ]; then
  cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" -DFPC_BUILD_TESTS=$tests
elif [ "$tests" = ON ] && ! grep -q '^FPC_BUILD_TESTS:BOOL=ON' "$build_dir/CMakeCache.txt"; then
  cmake -S . -B "$build_dir" -DFPC_BUILD_TESTS=ON
fi
cmake --build "$build_dir" -j"$(nproc)"
