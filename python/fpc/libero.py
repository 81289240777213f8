"""fpc.libero run as a script: `python python/fpc/libero.py COMMAND ...` is `python -m fpc.libero COMMAND ...`
without `import fpc` (the compiled module), as tests/libero_harness_test.py runs it (under the sanitizer
build too), and the same names for a script that loads this file by its path (bench/libero_step.py).
The code is the package fpc/libero/ beside this file, which `import fpc.libero` finds first (a package
wins over a module of the same name); here it is loaded by its path, as _fpc_libero, the name by which
the worker processes of `expert --jobs N` (which run this file again) find its functions.
"""
import importlib.util
import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
if __name__ == "__main__":  # run as a script: its folder (fpc/) must not shadow LIBERO's `libero` package
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

if "_fpc_libero" not in sys.modules:
    _spec = importlib.util.spec_from_file_location("_fpc_libero", os.path.join(_HERE, "libero", "__init__.py"),
                                                   submodule_search_locations=[os.path.join(_HERE, "libero")])
    sys.modules["_fpc_libero"] = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(sys.modules["_fpc_libero"])
globals().update({name: getattr(sys.modules["_fpc_libero"], name) for name in sys.modules["_fpc_libero"].__all__})

if __name__ == "__main__":
    sys.exit(main())  # noqa: F821 (main: the package's, above)
