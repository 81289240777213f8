"""The shipped LIBERO models: models/libero/SUITE/policy and models/libero/SUITE/supervisor, which
`eval` uses when --policy and --supervisor are left at `shipped` (as `fpc eval` uses models/).
They are looked for in ./models/libero, in the installed package's fpc/models/libero, and in a
models/libero above the package (a checkout: python/fpc/libero or build/python/fpc/libero).
"""
import pathlib

from .checks import LiberoError

SHIPPED = "shipped"  # the default of --policy and --supervisor


def shipped_roots():
    """The folders that may hold the shipped LIBERO models, in the order they are tried."""
    here = pathlib.Path(__file__).resolve().parent  # .../fpc/libero
    roots = [pathlib.Path("models/libero"), here.parent / "models" / "libero"]
    roots += [p / "models" / "libero" for p in list(here.parents)[1:5]]
    return roots


def shipped_suites():
    """The suites that have a shipped policy, from the first root that has any."""
    for root in shipped_roots():
        suites = sorted(p.parent.parent.name for p in root.glob("*/policy/config.json"))
        if suites:
            return suites
    return []


def shipped_model(suite, kind):
    """models/libero/SUITE/KIND (KIND policy or supervisor) as a path string; LiberoError, naming the
    suites that have one, when none is shipped."""
    for root in shipped_roots():
        d = root / suite / kind
        if (d / "config.json").is_file():
            return str(d)
    have = shipped_suites()
    raise LiberoError(f"fpc ships no LIBERO {kind} for {suite} (models/libero/ has models for "
                      f"{', '.join(have) if have else 'no suite'})")


def resolve_shipped(args, supervised=True):
    """--policy and --supervisor of a command: `shipped` becomes models/libero/SUITE/...; a run of
    no supervised configuration (supervised False) takes the shipped supervisor when there is one
    (so that adding one later resumes the same run) and none otherwise."""
    def shipped(kind):
        try:
            return shipped_model(args.suite, kind)
        except LiberoError as e:
            raise LiberoError(f"--{kind} {SHIPPED} (the default): {e}; pass --{kind} DIR, a model trained by "
                              f"scripts/libero_replica.sh {args.suite}" +
                              (", or --supervisor none" if kind == "supervisor" else "")) from None
    if getattr(args, "policy", None) == SHIPPED:
        args.policy = shipped("policy")
    if getattr(args, "supervisor", None) == SHIPPED:
        try:
            args.supervisor = shipped_model(args.suite, "supervisor")
        except LiberoError:
            args.supervisor = shipped("supervisor") if supervised else "none"


def shipped_recipe(suite):
    """models/libero/SUITE/recipe.json: how the shipped models were made (suite, tasks, seeds, the
    command), checked; LiberoError as shipped_model's when the suite has none."""
    from .checks import INT, STRING, check_fields, read_json
    folder = pathlib.Path(shipped_model(suite, "policy")).parent
    return check_fields(read_json(folder / "recipe.json"), str(folder / "recipe.json"),
                        {"suite": STRING, "tasks": STRING, "command": STRING}, {"policy_seed": INT})


def shipped_command(args):
    """`shipped`: the suites fpc ships LIBERO models for, a line each (suite, folder, tasks, tab
    separated); with --suite S that suite's line, with --tasks too only its tasks (for scripts)."""
    if args.suite:
        recipe = shipped_recipe(args.suite)
        if args.tasks:
            print(recipe["tasks"])
        else:
            print(f"{args.suite}\t{pathlib.Path(shipped_model(args.suite, 'policy')).parent}\ttasks {recipe['tasks']}")
        return 0
    if args.tasks:
        raise LiberoError("--tasks: needs --suite")
    for suite in shipped_suites():
        print(f"{suite}\t{pathlib.Path(shipped_model(suite, 'policy')).parent}\ttasks {shipped_recipe(suite)['tasks']}")
    return 0
