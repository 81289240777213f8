#!/usr/bin/env bash
# Sets up everything the tests use (scripts/setup.sh --all: Debian packages and .venv, only what is
# missing), builds, and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh --all
ctest --test-dir build --output-on-failure -j"$(nproc)" --timeout 900
