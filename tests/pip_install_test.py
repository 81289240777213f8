#!/usr/bin/env python3
"""`pip install .` as a user runs it: a fresh virtual environment (Debian's Python 3.11, none of its
site packages), pip install of the checkout (pyproject.toml: scikit-build-core builds the C++ core;
build isolation, so pip fetches the pinned build requirements), then, from a folder outside the
checkout, `import fpc`, the installed `fpc` command with the shipped models it carries, and the
Python module's tests (tests/python) on that environment with their peers at requirements.txt's pins.
Usage: pip_install_test.py SOURCE_DIR [PYTHON]. The build folder is SOURCE_DIR/build-pip-TAG, at the
depth of build/, so that the compiler cache (CCACHE_BASEDIR) serves what build/ compiled."""
import os
import shutil
import subprocess
import sys
import tempfile

SRC = os.path.abspath(sys.argv[1])
PYTHON = sys.argv[2] if len(sys.argv) > 2 else "/usr/bin/python3"
failures = []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[-4000:]}")


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


tmp = tempfile.mkdtemp(prefix="fpc_pip_install_")
try:
    venv = os.path.join(tmp, "venv")
    r = run([PYTHON, "-m", "venv", venv])
    check(f"a fresh venv from {PYTHON}", r.returncode == 0, r.stderr)
    py, pip = os.path.join(venv, "bin", "python"), [os.path.join(venv, "bin", "python"), "-m", "pip",
                                                     "--disable-pip-version-check", "--no-input"]
    # The compiler CMake picks for build/ (scikit-build-core would take python's sysconfig CXX, g++,
    # the same GCC under another name, which the compiler cache keeps apart).
    env = dict(os.environ, CCACHE_BASEDIR=SRC, CCACHE_NOHASHDIR="1")
    env.setdefault("CC", "cc")
    env.setdefault("CXX", "c++")
    env.pop("PYTHONPATH", None)
    r = run(pip + ["install", SRC, "--config-settings=build-dir=" + os.path.join(SRC, "build-pip-{wheel_tag}")], env=env,
            timeout=3000)
    check("pip install . (scikit-build-core)", r.returncode == 0, r.stdout[-3000:] + r.stderr)

    away = os.path.join(tmp, "elsewhere")  # no models/ here, no checkout
    os.makedirs(away)
    r = run([py, "-c", "import fpc, sys; print(fpc.__file__); print(fpc.render_delta(0.0, 0.0, 0.2, 0.0))"], cwd=away,
            env=env)
    check("import fpc from the venv's site-packages", r.returncode == 0 and
          r.stdout.startswith(os.path.join(venv, "lib")) and "No. Move up. Large." in r.stdout, r.stdout + r.stderr)
    code = ("import fpc, numpy as np; s = fpc.Supervisor.embedded(); "
            "print(s.ask_text(np.zeros((96, 96, 3), np.uint8), 'open the drawer'))")
    r = run([py, "-c", code], cwd=away, env=env)
    check("the embedded supervisor from the models the package carries", r.returncode == 0 and
          r.stdout.startswith(("Yes.", "No.")), r.stdout + r.stderr)
    # the shipped LIBERO models (models/libero/) in the package too (fpc.libero imports no LIBERO)
    r = run([py, "-c", "from fpc.libero import shipped_model; print(shipped_model('libero_object', 'supervisor'))"],
            cwd=away, env=env)
    check("the shipped LIBERO models from the package", r.returncode == 0 and
          r.stdout.strip().startswith(os.path.join(venv, "lib")), r.stdout + r.stderr)
    fpc = os.path.join(venv, "bin", "fpc")
    out = os.path.join(away, "eval")
    r = run([fpc, "eval", "--tasks", "drawer", "--trials", "1", "--configs", "fpc", "--out", out], cwd=away,
            env=env, timeout=600)
    check("the installed fpc command: eval with the shipped policy and supervisor", r.returncode == 0 and
          os.path.isfile(os.path.join(out, "episodes.jsonl")), r.stdout + r.stderr)

    # What tests/python needs, at requirements.txt's pins (not all of it: LIBERO alone is 2 GB).
    r = run(pip + ["install", "-c", os.path.join(SRC, "requirements.txt"), "pytest", "openpi-client", "websockets",
                   "typing_extensions"], env=env, timeout=900)
    check("pytest and openpi-client into the venv, at requirements.txt's pins", r.returncode == 0, r.stderr)
    r = run([py, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", os.path.join(SRC, "tests", "python")], cwd=away,
            env=dict(env, FPC=fpc), timeout=900)
    print(r.stdout[-1500:], flush=True)
    check("the Python module's tests on the installed package", r.returncode == 0, r.stdout + r.stderr)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("pip install test passed")
