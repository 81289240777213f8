"""What the tests that run fpc's servers and the real peer code of ../shared/peers (or $FPC_PEERS)
share: finding the peers (exit 77, skipped, without them), ports, starting fpc's servers, and
starting and stopping the peer servers of peer_servers.py. Every process started is appended to `procs` for the caller's
cleanup."""
import os
import re
import socket
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def use_peers(src, needs):
    """The peers' directory, put on sys.path (websockets, openpi's client); exits 77 when the file
    `needs` (relative to openpi_client/) is not there."""
    peers = os.environ.get("FPC_PEERS") or os.path.join(src, "..", "shared", "peers")
    if not os.path.isfile(os.path.join(peers, "openpi", "packages", "openpi-client", "src", "openpi_client", needs)):
        print(f"SKIP: no openpi client under {peers} (set FPC_PEERS to a checkout of ../shared/peers)")
        sys.exit(77)
    os.environ["FPC_PEERS"] = os.path.abspath(peers)
    sys.path[:0] = [os.path.join(peers, "websockets", "src"),
                    os.path.join(peers, "openpi", "packages", "openpi-client", "src"), HERE]
    return peers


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
    """Starts peer_servers.py KIND on a free port; returns (process, port)."""
    port = free_port()
    p = subprocess.Popen(["/usr/bin/python3", os.path.join(HERE, "peer_servers.py"), kind, str(port), log],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    procs.append(p)
    if not wait_port(port, p):
        raise RuntimeError(f"peer server {kind} did not start: " + (p.stderr.read() if p.poll() is not None else ""))
    return p, port


def stop(p, timeout=10):
    """SIGTERM, then SIGKILL after `timeout` seconds."""
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
