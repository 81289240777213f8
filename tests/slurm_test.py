#!/usr/bin/python3
"""scripts/slurm/*.sbatch on a real one-node Slurm cluster that this test starts itself (Debian's
munge, slurmctld and slurmd, its own key, ports, state and spool in a temp directory) and stops
by PID: gen-data over a tree of two RLDS datasets (the bundled Bridge shard and a sim recording)
as an array job and a dependent merge job, equal to one process per dataset; a resubmitted array
that skips its finished shards; a failed array whose merge never runs; fpc eval as an array (and
as a sweep over FPC_POLICIES) merged into what one process writes.
Needs root (SlurmUser=root, munged as the munge user); exits 77 (skipped) otherwise.
Usage: slurm_test.py PATH_TO_FPC SOURCE_DIR"""
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

FPC, SRC = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
PEERS_DATA = os.path.join(SRC, "..", "shared", "data", "rlds", "bridge_dataset", "1.0.0")
BRIDGE = next(p for p in [os.path.join(SRC, "data", "rlds", "bridge_dataset", "1.0.0"), PEERS_DATA]
              if os.path.isfile(os.path.join(p, "dataset_info.json")))
failures = []


def check(name, cond, detail=""):
    if not cond:
        failures.append(f"{name}: {detail}")


if os.geteuid() != 0:
    print("slurm test: skipped (needs root: SlurmUser=root and munged as the munge user)")
    sys.exit(77)
for tool in ("munged", "slurmctld", "slurmd", "sbatch", "sinfo"):
    if not shutil.which(tool) and not os.path.exists(f"/usr/sbin/{tool}"):
        print(f"slurm test: {tool} not found: scripts/setup.sh --all installs munge, slurmctld, slurmd and slurm-client")
        sys.exit(1)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(*args, env=None, timeout=300, check_rc=True):
    r = subprocess.run(list(args), capture_output=True, text=True, timeout=timeout, env=env)
    if check_rc and r.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: exit {r.returncode}\n{r.stdout}{r.stderr}")
    return r


tmp = tempfile.mkdtemp(prefix="fpc_slurm_")
os.chmod(tmp, 0o755)
pidfiles = []
try:
    # munge: a fresh key, its own socket.
    munge = os.path.join(tmp, "munge")
    os.mkdir(munge)
    with open(os.path.join(munge, "key"), "wb") as f:
        f.write(os.urandom(1024))
    shutil.chown(munge, "munge", "munge")
    shutil.chown(os.path.join(munge, "key"), "munge", "munge")
    os.chmod(os.path.join(munge, "key"), 0o400)
    os.chmod(munge, 0o711)
    sock = os.path.join(munge, "sock")
    pidfiles.append(os.path.join(munge, "pid"))
    run("su", "-s", "/bin/sh", "munge", "-c",
        f"munged --socket={sock} --key-file={munge}/key --pid-file={munge}/pid --log-file={munge}/log "
        f"--seed-file={munge}/seed")

    host = socket.gethostname().split(".")[0]
    mem_mb = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // (1 << 20)
    for d in ("state", "spool", "log", "jobs"):
        os.mkdir(os.path.join(tmp, d))
    conf = os.path.join(tmp, "slurm.conf")
    with open(conf, "w") as f:
        f.write(f"""ClusterName=fpctest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
StateSaveLocation={tmp}/state
SlurmdSpoolDir={tmp}/spool
SlurmctldPidFile={tmp}/slurmctld.pid
SlurmdPidFile={tmp}/slurmd.pid
SlurmctldLogFile={tmp}/log/slurmctld.log
SlurmdLogFile={tmp}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
InactiveLimit=0
MinJobAge=60
NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} RealMemory={mem_mb} State=UNKNOWN
PartitionName=fpc Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLURM_")}
    env.update(SLURM_CONF=conf, FPC=FPC)
    pidfiles += [os.path.join(tmp, "slurmctld.pid"), os.path.join(tmp, "slurmd.pid")]
    run("slurmctld", "-f", conf, env=env)
    run("slurmd", "-f", conf, "-N", host, env=env)
    deadline = time.time() + 60
    while time.time() < deadline:
        r = run("sinfo", "-h", "-o", "%T", env=env, check_rc=False)
        if r.returncode == 0 and r.stdout.strip() == "idle":
            break
        time.sleep(0.5)
    else:
        raise RuntimeError("the test cluster did not come up: " + r.stdout + r.stderr +
                           open(os.path.join(tmp, "log", "slurmctld.log")).read()[-2000:])

    jobs = os.path.join(tmp, "jobs")
    small = ["--cpus-per-task=1", "--mem=500M", f"--output={jobs}/%x-%A_%a.log"]

    def sbatch(script, *args, array=None, wait=False, dependency=None, extra_env=None):
        cmd = ["sbatch", "--parsable", *small]
        if array:
            cmd.append(f"--array={array}")
        if dependency:
            cmd.append(f"--dependency=afterok:{dependency}")
        if wait:
            cmd.append("--wait")
        cmd += [os.path.join(SRC, "scripts", "slurm", script), *args]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env={**env, **(extra_env or {})}, cwd=tmp)
        return r, r.stdout.strip().split(";")[0]

    # gen-data over a tree: the Bridge shard and a sim recording.
    root = os.path.join(tmp, "tree")
    os.makedirs(os.path.join(root, "bridge_dataset"))
    os.symlink(BRIDGE, os.path.join(root, "bridge_dataset", "1.0.0"))
    run(FPC, "sim", "record", "--task", "all", "--episodes", "1", "--seed", "5", "--out",
        os.path.join(root, "fpc_sim", "1.0.0"), "--quiet")
    out = os.path.join(tmp, "failure")
    t0 = time.time()
    r, jid = sbatch("gen_data.sbatch", root, out, array="0-2")
    check("gen-data array submitted", r.returncode == 0 and jid.isdigit(), r.stdout + r.stderr)
    r, _ = sbatch("merge.sbatch", "gen-data", out, dependency=jid, wait=True)
    check("gen-data merge job", r.returncode == 0, r.stdout + r.stderr + "".join(
        open(os.path.join(jobs, f)).read() for f in os.listdir(jobs)))
    print(f"slurm gen-data array + merge: {time.time() - t0:.1f} s")
    for rel in ("bridge_dataset/1.0.0", "fpc_sim/1.0.0"):
        single = os.path.join(tmp, "single", rel)
        run(FPC, "gen-data", "--rlds", os.path.join(root, rel), "--out", single, "--quiet", "--no-preview")
        merged = os.path.join(out, rel, "merged")
        same = os.path.isfile(os.path.join(merged, "fpc_failure.jsonl")) and \
            open(os.path.join(merged, "fpc_failure.jsonl")).read() == open(os.path.join(single, "fpc_failure.jsonl")).read()
        check(f"{rel}: merged records equal one process's", same)
        if same:
            a = json.load(open(os.path.join(merged, "stats.json")))
            b = json.load(open(os.path.join(single, "stats.json")))
            check(f"{rel}: merged from the array's three shards", a.pop("merged_from") == ["0/3", "1/3", "2/3"])
            b.pop("shard")
            check(f"{rel}: stats equal", a == b, (a, b))

    # Resubmitted as it is: every shard is complete, nothing is rewritten.
    jsonl = os.path.join(out, "bridge_dataset", "1.0.0", "shards", "1", "fpc_failure.jsonl")
    before = os.path.getmtime(jsonl)
    r, jid = sbatch("gen_data.sbatch", root, out, array="0-2", wait=True)
    logs = "".join(open(os.path.join(jobs, f)).read() for f in os.listdir(jobs) if f.startswith(f"fpc-gen-data-{jid}"))
    check("resubmitted array skips finished shards", r.returncode == 0 and os.path.getmtime(jsonl) == before and
          logs.count("is complete") == 6, r.stderr + logs)

    # A failing array: the dependent merge never runs (and is cancelled, not left pending).
    r, jid = sbatch("gen_data.sbatch", os.path.join(tmp, "nowhere"), os.path.join(tmp, "bad"), array="0-1")
    r, merge_jid = sbatch("merge.sbatch", "gen-data", os.path.join(tmp, "bad"), dependency=jid, wait=True)
    state = run("scontrol", "show", "job", merge_jid, env=env, check_rc=False).stdout
    check("merge after a failed shard never runs", "JobState=CANCELLED" in state and "DependencyNeverSatisfied" in
          state and not os.path.exists(os.path.join(tmp, "bad")), state + r.stderr)

    # fpc eval as an array, and a sweep over policies, against one process on the same grid.
    grid = ["--policy", "expert", "--expert-noise", "0.02", "--supervisor", "oracle", "--tasks", "pick_place,drawer",
            "--trials", "2", "--configs", "fpc,no-supervisor", "--sheets", "2"]
    single = os.path.join(tmp, "eval_single")
    subprocess.run([FPC, "eval", *grid, "--out", single, "--jobs", "1"], check=True, capture_output=True, cwd=tmp)
    ref = json.load(open(os.path.join(single, "results.json")))

    def comparable(r):
        r = dict(r, options=dict(r["options"]))
        r.pop("merged_from", None)
        r["options"].pop("jobs")
        r["configs"] = {k: {kk: vv for kk, vv in v.items() if kk != "latency"} for k, v in r["configs"].items()}
        return r

    ev = os.path.join(tmp, "eval")
    r, jid = sbatch("eval.sbatch", ev, *grid, array="0-2")
    r, _ = sbatch("merge.sbatch", "eval", ev, dependency=jid, wait=True)
    merged = os.path.join(ev, "merged", "results.json")
    check("eval array + merge", r.returncode == 0 and os.path.isfile(merged), r.stdout + r.stderr)
    if os.path.isfile(merged):
        m = comparable(json.load(open(merged)))
        check("eval merged equals one process", m == comparable(ref), [k for k in m if m[k] != comparable(ref).get(k)])
    sweep = os.path.join(tmp, "sweep")
    r, jid = sbatch("eval.sbatch", sweep, *grid[2:], array="0-1", extra_env={"FPC_POLICIES": "expert"})
    r, _ = sbatch("merge.sbatch", "eval", sweep, dependency=jid, wait=True)
    merged = os.path.join(sweep, "expert", "merged", "results.json")
    check("eval sweep over FPC_POLICIES", r.returncode == 0 and os.path.isfile(merged) and
          comparable(json.load(open(merged))) == comparable(ref), r.stdout + r.stderr)
finally:
    subprocess.run(["scancel", "--full", "--quiet", "-u", "root"], capture_output=True,
                   env={**os.environ, "SLURM_CONF": os.path.join(tmp, "slurm.conf")})
    for pidfile in reversed(pidfiles):
        try:
            pid = int(open(pidfile).read().split()[0])
            os.kill(pid, 15)
            for _ in range(100):
                os.kill(pid, 0)
                time.sleep(0.05)
            os.kill(pid, 9)
        except (OSError, ValueError):
            pass
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("FAILED:\n  " + "\n  ".join(failures))
    sys.exit(1)
print("slurm test: all checks passed")
