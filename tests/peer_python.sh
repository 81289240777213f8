#!/bin/sh
# Runs a test on the python of the published peers (.venv, which scripts/setup.sh --all makes from
# requirements.txt): peer_python.sh PYTHON ARGS... When PYTHON is not there the test is skipped
# (exit 77) with what to run; under CI (CI=true) that is a failure.
py="$1"
shift
if [ ! -x "$py" ]; then
  case "$CI" in
    1 | true | TRUE | True | yes)
      echo "FAIL (CI=true, peers are required): no $py; scripts/setup.sh --all makes it from requirements.txt"
      exit 1
      ;;
  esac
  echo "SKIP: no $py; run scripts/setup.sh --all, which makes it from requirements.txt"
  exit 77
fi
exec "$py" "$@"
