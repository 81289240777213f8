"""The `fpc` command of an installed package (pip install .): runs the CLI that the wheel carries
in fpc/bin, which finds its modules (libfpc_learn.so, ...) and the shipped models in fpc/."""
import os
import sys


def main():
    exe = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bin", "fpc")
    if not os.access(exe, os.X_OK):
        sys.exit(f"fpc: the CLI is not installed at {exe} (it comes with `pip install .`; in a build tree, run build/fpc)")
    os.execv(exe, [exe] + sys.argv[1:])


if __name__ == "__main__":
    main()
