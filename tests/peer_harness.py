"""What the tests that run fpc's servers against real peer code share: finding the peers, ports,
starting fpc's servers, and starting and stopping the peer servers of peer_servers.py. Every process
started is appended to `procs` for the caller's cleanup.

Two kinds of peers. The published ones (openpi-client, websockets, json-numpy, FastAPI, Flask, the
OpenAI SDK) come from PyPI through requirements.txt, installed by scripts/setup.sh --all into .venv, whose
python runs these tests. The code that is on no registry (openpi's server module, CogACT's
ensembler) is looked up in $FPC_PEERS, else ../shared/peers beside the repository. A peer that is
missing skips what needs it (exit 77 at the end), with a message naming what to install; under CI
(CI=true) it is a failure instead, so that CI never passes by skipping."""
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")
INSTALL = "run scripts/setup.sh --all: it installs requirements.txt into .venv, whose python runs this test"
OPENPI_SERVER = os.path.join("openpi", "src", "openpi", "serving", "websocket_policy_server.py")
skipped = []


class MissingPeer(Exception):
    """Peer code a part of a test needs is not there."""


def missing_exit(message):
    """Ends the whole test because a peer is missing: exit 77 (skipped), or 1 under CI."""
    print(("FAIL (CI=true, peers are required): " if CI else "SKIP: ") + message, flush=True)
    sys.exit(1 if CI else 77)


def use_peers(modules=("openpi_client.websocket_client_policy", "openpi_client.msgpack_numpy",
                       "websockets.sync.client")):
    """Imports the published peers the test needs; ends the test (missing_exit) if one is not there."""
    import importlib
    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError as e:
            missing_exit(f"{sys.executable} cannot import {m} ({e}); {INSTALL}")
    os.environ["FPC_PEERS"] = peers_dir()


def peers_dir():
    return os.path.abspath(os.environ.get("FPC_PEERS") or os.path.join(SRC, "..", "shared", "peers"))


def shared_peer(rel):
    """The path of peer code that is on no registry, under $FPC_PEERS or ../shared/peers; raises
    MissingPeer naming it when it is not there."""
    path = os.path.join(peers_dir(), rel)
    if not os.path.isfile(path):
        raise MissingPeer(f"{rel} is not under {peers_dir()} (it is on no registry: set FPC_PEERS to a folder "
                          "holding it, as ../shared/peers does)")
    return path


def shared_data(rel):
    """The path of real data too large to commit (the LeRobot G1 dataset), under $FPC_DATA, else the
    data folder beside $FPC_PEERS, else ../shared/data; raises MissingPeer naming it when absent."""
    places = [os.environ.get("FPC_DATA"), os.path.join(os.path.dirname(peers_dir()), "data"),
              os.path.join(SRC, "..", "shared", "data")]
    for base in places:
        if base and os.path.exists(os.path.join(base, rel)):
            return os.path.abspath(os.path.join(base, rel))
    raise MissingPeer(f"{rel} is not under $FPC_DATA, {os.path.join(os.path.dirname(peers_dir()), 'data')} or "
                      "../shared/data (set FPC_DATA to the folder holding it)")


def skip(what, why):
    """Records a part of the test left out for a missing peer (a failure under CI: see exit_code)."""
    skipped.append(f"{what}: {why}")
    print(("FAIL " if CI else "SKIP ") + f"{what}: {why}", flush=True)


def exit_code(failures):
    """1 on failures (or, under CI, on skipped parts), 77 when parts were skipped, else 0."""
    if failures or (skipped and CI):
        return 1
    return 77 if skipped else 0


def kill_all(procs):
    """Kills what is still running of `procs` and empties it."""
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()
    procs.clear()


def finish(failures, passed):
    """Prints the failures (or `passed` when nothing failed or was skipped) and exits (exit_code)."""
    if failures:
        print("\n".join(failures))
    elif not skipped:
        print(passed)
    sys.exit(exit_code(failures))


def start_fpc(fpc, args, pattern, procs, env=None):
    """Starts `fpc ARGS` (a server) and returns (process, port): the port is group 1 of `pattern`
    in the first line it prints."""
    p = subprocess.Popen([fpc] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    procs.append(p)
    line = p.stdout.readline()
    m = re.search(pattern, line)
    if not m:
        raise RuntimeError(f"fpc {args[0]} did not start: {line} {p.stderr.read()}")
    return p, int(m.group(1))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port, proc, timeout=60):
    end = time.time() + timeout
    while time.time() < end:
        if proc.poll() is not None:
            return False
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return True
        except OSError:
            time.sleep(0.1)
    return False


def peer(kind, log, procs):
    """Starts peer_servers.py KIND on a free port with this python; returns (process, port). Raises
    MissingPeer for the openpi kinds without openpi's server module."""
    if kind.startswith("openpi"):
        shared_peer(OPENPI_SERVER)
    port = free_port()
    p = subprocess.Popen([sys.executable, os.path.join(HERE, "peer_servers.py"), kind, str(port), log],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    procs.append(p)
    if not wait_port(port, p):
        raise RuntimeError(f"peer server {kind} did not start: " + (p.stderr.read() if p.poll() is not None else ""))
    return p, port


def threads_of(pid):
    """What each thread of process `pid` is doing: its name, state and kernel wait channel from /proc,
    and every thread's backtrace from gdb when it is installed (a diagnosis of a process that does
    not exit)."""
    lines = []
    for tid in sorted(os.listdir(f"/proc/{pid}/task"), key=int):
        def read(name):
            try:
                with open(f"/proc/{pid}/task/{tid}/{name}") as f:
                    return f.read().strip()
            except OSError:
                return "?"
        state = read("stat").rsplit(")", 1)[-1].split()[:1]
        lines.append(f"thread {tid} {read('comm')} state {' '.join(state)} wchan {read('wchan')}")
    gdb = shutil.which("gdb")
    if gdb:
        try:
            r = subprocess.run([gdb, "-batch", "-p", str(pid), "-ex", "thread apply all bt 30"],
                               capture_output=True, text=True, timeout=120)
            lines.append(r.stdout[-20000:])
        except subprocess.TimeoutExpired:
            lines.append("gdb: no backtrace within 120 s")
    return "\n".join(lines)


def sigterm_and_wait(p, timeout=60):
    """SIGTERM to a server, then its exit, with status 0, within `timeout` seconds (a sanitizer
    build exits slowly on a busy machine). Its pipes are drained meanwhile, so a long report on
    stderr (a sanitizer's) cannot fill the pipe and hold the process. Returns None when it exited
    with 0; otherwise its status and the end of its stderr, or, when it did not exit, what its
    threads were doing (threads_of), and kills it."""
    p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        diagnosis = f"still running {timeout} s after SIGTERM:\n" + threads_of(p.pid)
        p.kill()
        _, err = p.communicate()
        return diagnosis + "\nstderr (end):\n" + tail_of(err)
    if p.returncode == 0:
        return None
    return f"exited with status {p.returncode} after SIGTERM; stderr (end):\n" + tail_of(err)


def tail_of(text, limit=20000):
    """The last `limit` characters of a pipe's text (None when it was not a pipe)."""
    if text is None:
        return "(not captured)"
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    return text[-limit:]


def stop(p, timeout=10):
    """SIGTERM, then SIGKILL after `timeout` seconds."""
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
