"""fpc in SIMPLER (issue 52), on .venv-simpler's python (scripts/setup.sh --simpler) with SimplerEnv and
ManiSkill2_real2sim from $FPC_PEERS/simpler (else ../shared/peers): a SIMPLER process without
fpc's Vulkan layer finds no device SAPIEN 2.2 accepts on SwiftShader, and with it renders; the
stand-in table holds the objects where SIMPLER's missing table mesh lets them fall; one WidowX
episode (the spoon on the towel) runs through fpc.Controller in SimplerEnv's loop and succeeds, its
outputs complete; a demo from a drawn placement is written as RLDS in Bridge's layout that fpc
inspect and gen-data --spec bridge read; bad input is one line and exit 1.
Usage: simpler_test.py BUILD_DIR SOURCE_DIR. Skips (77) without the peers; fails under CI=true."""
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from peer_harness import missing_exit, peers_dir  # noqa: E402

BUILD, SOURCE = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
for rel in ("simpler/SimplerEnv/simpler_env/__init__.py",
            "simpler/ManiSkill2_real2sim/mani_skill2_real2sim/__init__.py"):
    if not os.path.isfile(os.path.join(peers_dir(), rel)):
        missing_exit(f"{rel} is not under {peers_dir()} (SimplerEnv is on no registry: set FPC_PEERS)")
try:
    import sapien.core  # noqa: F401
    import simpler_env  # noqa: F401
except ImportError as e:
    missing_exit(f"{sys.executable} cannot import SIMPLER ({e}): scripts/setup.sh --simpler makes .venv-simpler")

ENV = {**os.environ, "FPC_VULKAN_LAYER_PATH": os.path.join(BUILD, "vulkan"),
       "PYTHONPATH": os.path.join(BUILD, "python") + os.pathsep + os.environ.get("PYTHONPATH", "")}
failures = []


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def python(code, env=ENV):
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)


# 1. The layer: SAPIEN 2.2's renderer on SwiftShader without it, then with it.
RENDERER = "import sapien.core as s\ntry:\n    s.SapienRenderer(offscreen_only=True)\n    print('renders')\n" \
           "except RuntimeError as e:\n    print('refused:', e)\n"
bare = {k: v for k, v in ENV.items() if k not in ("VK_LAYER_PATH", "VK_INSTANCE_LAYERS")}
bare["VK_ICD_FILENAMES"] = "/usr/lib/chromium/vk_swiftshader_icd.json"
r = python(RENDERER, bare)
check("refused: Cannot find a suitable rendering device" in r.stdout,
      f"without fpc's layer SAPIEN 2.2 accepts no SwiftShader device ({r.stdout.strip()[-120:]})")
r = python("import os\nfrom fpc.simpler.env import vulkan_environment\nos.environ.update(vulkan_environment())\n"
           + RENDERER)
check(r.stdout.strip().endswith("renders"), f"with it SAPIEN 2.2 renders on SwiftShader ({r.stdout.strip()[-120:]})")

# 2. The stand-in table: the objects rest on it; without it (SIMPLER as it is here) they fall.
r = python("from fpc.simpler import make\n"
           "for stand_in in (True, False):\n"
           "    env = make('widowx_spoon_on_towel', stand_in=stand_in)\n"
           "    env.reset(options={'obj_init_options': {'episode_id': 0}})\n"
           "    print(stand_in, min(o.pose.p[2] for o in env.unwrapped.episode_objs))\n"
           "    env.close()\n")
z = {line.split()[0]: float(line.split()[1]) for line in r.stdout.splitlines() if line.split()[:1] in (["True"], ["False"])}
check(0.86 < z.get("True", -1) < 0.9, f"on the stand-in the spoon and the towel rest at the table's top (lowest z {z.get('True')})")
check(z.get("False", 1) < 0.5, f"without it they fall through, as SIMPLER's data here has it (lowest z {z.get('False')})")

# 3. One WidowX episode through fpc.Controller in SimplerEnv's loop.
with tempfile.TemporaryDirectory() as tmp:
    out = os.path.join(tmp, "run")
    r = subprocess.run([sys.executable, "-m", "fpc.simpler", "expert", "--through", "fpc", "--tasks",
                        "widowx_spoon_on_towel", "--episodes", "0", "--out", out], env=ENV, capture_output=True,
                       text=True, timeout=900)
    check(r.returncode == 0, f"python -m fpc.simpler expert --through fpc exits 0 ({r.stderr.strip()[-300:]})")
    records = [json.loads(x) for x in open(os.path.join(out, "episodes.jsonl"))] if r.returncode == 0 else []
    check(len(records) == 1 and records[0]["success"], f"the spoon is on the towel at the episode's end ({records})")
    check(bool(records) and records[0]["keyframes"] >= 2 and records[0]["steps"] == 60,
          "fpc.Controller saw the grasp's and the release's gripper changes as keyframes, over SIMPLER's 60 steps")
    check(sorted(os.listdir(out)) == ["episodes.jsonl", "results.json", "results.md", "results.png"],
          f"its outputs are complete, no partial file left ({sorted(os.listdir(out)) if os.path.isdir(out) else None})")
    md = open(os.path.join(out, "results.md")).read() if r.returncode == 0 else ""
    check("stand-in table" in md and "widowx_spoon_on_towel *" in md, "results.md names the stand-in table")

    # 3b. eval: the expert as fpc.Controller's policy with the shipped embedded supervisor (trained on
    # fpc's MuJoCo suite, not on SIMPLER: what is checked is that it is asked, not what it answers).
    ev = os.path.join(tmp, "eval")
    r = subprocess.run([sys.executable, "-m", "fpc.simpler", "eval", "--policy", "expert", "--supervisor",
                        os.path.join(SOURCE, "models", "supervisor"), "--configs", "fpc",
                        "--tasks", "widowx_carrot_on_plate", "--episodes", "5", "--out", ev], env=ENV,
                       capture_output=True, text=True, timeout=900)
    check(r.returncode == 0, f"python -m fpc.simpler eval exits 0 ({r.stderr.strip()[-300:]})")
    recs = [json.loads(x) for x in open(os.path.join(ev, "episodes.jsonl"))] if r.returncode == 0 else []
    check(len(recs) == 1 and recs[0]["keyframes"] >= 2 and len(recs[0]["calls"]) == recs[0]["keyframes"],
          f"the supervisor was asked at every keyframe of the carrot's episode ({recs})")
    check(sorted(os.listdir(ev)) == ["episodes.jsonl", "results.json", "results.md", "results.png"]
          and "widowx_carrot_on_plate *" in open(os.path.join(ev, "results.md")).read(),
          "eval's outputs are complete and name the stand-in")

    # 4. A demo from a drawn placement, as RLDS in Bridge's layout, read by fpc inspect and gen-data --spec bridge.
    demos = os.path.join(tmp, "demos")
    r = subprocess.run([sys.executable, "-m", "fpc.simpler", "record", "--tasks", "widowx_spoon_on_towel", "--demos", "1",
                        "--size", "64", "--out", demos], env=ENV, capture_output=True, text=True, timeout=900)
    check(r.returncode == 0 and "| widowx_spoon_on_towel * | 1 | 1 |" in r.stdout,
          f"python -m fpc.simpler record: the expert's demo succeeded ({(r.stdout + r.stderr).strip()[-300:]})")
    check(not os.path.exists(demos + ".partial"), "no staging folder is left once the dataset is complete")
    fpc_cli = os.path.join(BUILD, "fpc")
    r = subprocess.run([fpc_cli, "inspect", demos], capture_output=True, text=True, timeout=120)
    check(r.returncode == 0 and "1 episodes, 60 steps" in r.stdout and "[64x64x3] jpeg" in r.stdout
          and "open_is_one" in r.stdout, f"fpc inspect reads it as a Bridge-layout RLDS dataset ({r.stdout[-300:]})")
    r = subprocess.run([fpc_cli, "gen-data", "--rlds", demos, "--spec", "bridge", "--out", os.path.join(tmp, "gd")],
                       capture_output=True, text=True, timeout=300)
    check(r.returncode == 0 and "2 keyframes" in r.stdout + r.stderr,
          f"fpc gen-data --spec bridge finds its grasp and release ({(r.stdout + r.stderr).strip()[-200:]})")

    # 5. Bad input: one line, exit 1, nothing made.
    bad = os.path.join(tmp, "bad")
    r = subprocess.run([sys.executable, "-m", "fpc.simpler", "expert", "--tasks", "widowx_open_drawer", "--out", bad],
                       env=ENV, capture_output=True, text=True, timeout=120)
    check(r.returncode == 1 and "unknown task 'widowx_open_drawer'" in r.stderr and not os.path.exists(bad),
          f"an unknown task is one line and exit 1, nothing written ({r.stderr.strip()[-200:]})")

if failures:
    print(f"{len(failures)} check(s) failed")
    sys.exit(1)
print("all checks passed")
