"""What fpc.libero refuses, and how it says so: LiberoError (one line on stderr, exit 1), the
checks of the JSON files it reads (its own records, a model's config: each field it reads, nothing
nested too deep or not finite) and of its numeric options, the ranges of --tasks and --inits, and the
output folder, all before anything is written where they can be.
"""
import json
import math
import os
import pathlib


class LiberoError(Exception):
    """A bad argument or input file: main() prints its message as one line on stderr (`fpc.libero
    COMMAND: message`) and exits 1. Raised before anything is written where it can be."""


def first_line(e):
    """An exception's message up to its first line break (the C++ module's errors carry a stack after
    it), without libtorch's request for a better message."""
    text = str(e).strip().split("\n", 1)[0].split("(Could this error message be improved?", 1)[0].strip()
    return text or type(e).__name__


# The JSON files fpc.libero reads (its own records, a model's config) nest a few levels; the checks
# below refuse deeper values, NaN and Infinity (which Python's json reads but JSON does not have).
MAX_JSON_DEPTH = 32


def read_text(path):
    try:
        return pathlib.Path(path).read_text()
    except UnicodeDecodeError:
        raise LiberoError(f"{path}: not UTF-8 text") from None
    except OSError as e:
        raise LiberoError(f"{path}: cannot read it ({e.strerror or e})") from None


def parse_json(text, where, whole_file=True):
    """json.loads, its errors one line naming `where` (a file, or a file's line)."""
    try:
        return json.loads(text)
    except RecursionError:
        raise LiberoError(f"{where}: not JSON fpc can read (nested too deep)") from None
    except json.JSONDecodeError as e:
        at = f"line {e.lineno} column {e.colno}" if whole_file else f"column {e.colno}"
        raise LiberoError(f"{where}: not JSON ({e.msg} at {at})") from None


def read_json(path):
    return parse_json(read_text(path), str(path))


def shown(v):
    """A JSON value as a message shows it: short, never the whole of a list or an object."""
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return "a list"
    text = json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."


def bad_value(value, at=""):
    """The first place in parsed JSON (a path such as 'timing_ms.physics[3]') nested more than
    MAX_JSON_DEPTH levels deep or holding a number that is not finite, and what is wrong there; None
    if there is none. Iterative: a value nested as deep as json reads is no deeper a stack here."""
    stack = [(value, at, 0)]
    while stack:
        v, where, depth = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            return where, f"expected a finite number, got {shown(v)}"
        if isinstance(v, (dict, list)):
            if depth >= MAX_JSON_DEPTH:
                return where, f"nested more than {MAX_JSON_DEPTH} levels deep"
            if isinstance(v, dict):
                stack += [(x, f"{where}.{k}" if where else str(k), depth + 1) for k, x in v.items()]
            else:
                stack += [(x, f"{where}[{i}]", depth + 1) for i, x in enumerate(v)]
    return None


def _is_int(v):
    return type(v) is int  # not bool


def _is_number(v):
    return type(v) in (int, float) and math.isfinite(v)


# Field checks: (test, what is expected).
INT = (_is_int, "an integer")
COUNT = (lambda v: _is_int(v) and v >= 0, "an integer >= 0")
NUMBER = (_is_number, "a finite number")
BOOL = (lambda v: type(v) is bool, "true or false")
STRING = (lambda v: type(v) is str, "a string")
OBJECT = (lambda v: type(v) is dict, "an object")
LIST = (lambda v: type(v) is list, "a list")


def list_of(item):
    """The check of a list whose every item passes `item` (its third part: the item's check)."""
    return (lambda v: type(v) is list and all(item[0](x) for x in v), f"a list, each {item[1]}", item)


STRINGS, NUMBERS, BOOLS, COUNTS = list_of(STRING), list_of(NUMBER), list_of(BOOL), list_of(COUNT)


def check_fields(obj, where, required, optional=None, others_ok=True):
    """The fields of one JSON object of a file checked: `required` and `optional` map a field to its
    check; any other field must hold finite numbers and nest at most MAX_JSON_DEPTH levels. Raises
    LiberoError naming `where` (the file, and its line) and the field."""
    if type(obj) is not dict:
        raise LiberoError(f"{where}: expected a JSON object, got {shown(obj)}")
    optional = optional or {}
    for k, check in required.items():
        if k not in obj:
            raise LiberoError(f"{where}: no field {k!r} (expected {check[1]})")
    for k, v in obj.items():
        check = required.get(k) or optional.get(k)
        if check is not None:
            if not check[0](v):
                if len(check) > 2 and type(v) is list:  # the first item that is not what it should be
                    i = next(i for i, x in enumerate(v) if not check[2][0](x))
                    raise LiberoError(f"{where}: {k}[{i}]: expected {check[2][1]}, got {shown(v[i])}")
                raise LiberoError(f"{where}: {k}: expected {check[1]}, got {shown(v)}")
        elif others_ok:
            bad = bad_value(v, k)
            if bad:
                raise LiberoError(f"{where}: {bad[0]}: {bad[1]}")
    return obj


# The numeric options (those a command has): what each must be; checked before anything is written
# (the loop's own, as fpc.Controller checks them, by check_loop).
ARG_RANGES = {"max_steps": (0, "an integer >= 0 (0: the harness's limit)"), "render": (0, "an integer >= 0"),
              "horizon": (1, "an integer >= 1"), "history": (1, "an integer >= 1"), "threads": (1, "an integer >= 1"),
              "jobs": (1, "an integer >= 1"), "settle_steps": (0, "an integer >= 0"),
              "correction_steps": (1, "an integer >= 1"), "max_retries": (0, "an integer >= 0"),
              "regrasp_open_steps": (1, "an integer >= 1"), "regrasp_lift_steps": (0, "an integer >= 0"),
              "max_regrasps": (0, "an integer >= 0")}
FINITE_ARGS = ("grasp_offset", "small_step", "large_step", "lift", "oracle_tolerance", "regrasp_lift")


def check_numbers(args):
    """The numeric options of a command: in range, and the floats finite (argparse reads 'nan')."""
    for k, (lo, expected) in ARG_RANGES.items():
        v = getattr(args, k, None)
        if v is not None and v < lo:
            raise LiberoError(f"--{k.replace('_', '-')} {v}: expected {expected}")
    for k in FINITE_ARGS:
        v = getattr(args, k, None)
        if v is not None and not math.isfinite(v):
            raise LiberoError(f"--{k.replace('_', '-')} {v}: expected a finite number")
    if getattr(args, "oracle_tolerance", 0.0) < 0:
        raise LiberoError(f"--oracle-tolerance {args.oracle_tolerance}: expected a number >= 0 (m)")


def parse_range(text, limit, what, tool="fpc.libero"):
    """'0-9' or '0,3,5' -> list of ints below limit; anything else ends the command naming `tool`."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise SystemExit(f"{tool}: --{what} '{text}': expected N, N-M or a comma list")
        if a > b:
            raise SystemExit(f"{tool}: --{what} '{text}': {part} is empty (expected N-M with N <= M)")
        if not 0 <= a <= b < limit:
            raise SystemExit(f"{tool}: --{what} '{text}': outside 0-{limit - 1}")
        out += range(a, b + 1)
    return out


def make_out_dir(path, option="--out"):
    """mkdir -p of an output folder; an existing file there is an error, not a traceback."""
    path = pathlib.Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise LiberoError(f"{option} {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LiberoError(f"{option} {path}: cannot make the folder ({e.strerror or e})") from None
    return path
