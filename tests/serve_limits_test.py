#!/usr/bin/python3
"""Limits of fpc's servers and deadlines of its clients against hostile and careless peers, over
real sockets: `fpc serve-supervisor` with pixel bombs (JPEG and PNG), truncated JPEGs, bodies over
the limit (8 at once), wrong JSON types, slow clients trickling a byte a second, a full connection
table, websocket upgrades and an API key; `fpc serve` with slow and surplus connections (a health
probe still answered while the table is full); and fpc's OpenAI client against a server that
trickles its answer or streams an endless body (fail-safe within timeout x attempts, never out of
memory).
Usage: serve_limits_test.py PATH_TO_FPC"""
import base64
import http.server
import io
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

FPC = sys.argv[1]
failures, procs = [], []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[:3000]}")


def start(args, pattern, env=None):
    return peer_harness.start_fpc(FPC, args, pattern, procs, env)


def rss_mb(p, field="VmRSS"):
    for line in open(f"/proc/{p.pid}/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return 0.0


def raw_request(port, data, timeout=30):
    """Sends bytes on a fresh connection; returns (status, headers+body text, seconds)."""
    t0 = time.time()
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        try:
            s.sendall(data)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered (and closed) before taking all of it
        got = b""
        try:
            while True:
                b = s.recv(65536)
                if not b:
                    break
                got += b
        except (ConnectionResetError, socket.timeout):
            pass
    m = re.match(rb"HTTP/1\.[01] (\d+)", got)
    return (int(m.group(1)) if m else 0), got.decode("utf-8", "replace"), time.time() - t0


def post(port, body, headers=None, path="/v1/chat/completions"):
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    head = f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
    for k, v in (headers or {}).items():
        head += f"{k}: {v}\r\n"
    head += f"Content-Length: {len(data)}\r\n\r\n"
    status, text, secs = raw_request(port, head.encode() + data)
    body_text = text.split("\r\n\r\n", 1)[1] if "\r\n\r\n" in text else ""
    return status, body_text, secs


def get(port, path="/health", headers=None):
    head = f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    for k, v in (headers or {}).items():
        head += f"{k}: {v}\r\n"
    return raw_request(port, (head + "\r\n").encode())


def chat(url, prompt="Is the block grasped?"):
    return {"model": "fpc-supervisor", "messages": [{"role": "user", "content": [
        {"type": "image_url", "image_url": {"url": url}}, {"type": "text", "text": prompt}]}]}


def jpeg_bytes(size=128):
    img = Image.new("RGB", (size, size))
    img.putdata([((x * 7) % 256, (y * 5) % 256, (x * y) % 256) for y in range(size) for x in range(size)])
    out = io.BytesIO()
    img.save(out, "JPEG", quality=90)
    return out.getvalue()


def data_url(b):
    return "data:image/jpeg;base64," + base64.b64encode(b).decode()


def slow_client(port, first, seconds, results, i):
    """Sends `first`, then one byte a second; records when the server closed the connection."""
    t0 = time.time()
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=seconds + 20)
        s.sendall(first)
        s.settimeout(1.0)
        while time.time() - t0 < seconds:
            try:
                if s.recv(4096) == b"":
                    break
            except socket.timeout:
                pass
            try:
                s.sendall(b"x")
            except OSError:
                break
        results[i] = time.time() - t0
        s.close()
    except OSError as e:
        results[i] = ("error", str(e))


try:
    jpeg = jpeg_bytes()
    server, port = start(["serve-supervisor", "--port", "0", "--threads", "1", "--request-timeout", "3",
                          "--max-body", "4000000"], r"http://127\.0\.0\.1:(\d+)/v1")
    status, body, _ = post(port, chat(data_url(jpeg)))
    check("a good request: 200 with an answer", status == 200 and
          json.loads(body)["choices"][0]["message"]["content"].split(".")[0] in ("Yes", "No"), body)
    rss0 = rss_mb(server)

    # A 5.6 KB JPEG whose header claims 20000 x 20000 pixels: refused before decoding.
    bomb = bytearray(jpeg)
    sof = bomb.find(b"\xff\xc0")
    bomb[sof + 5:sof + 9] = (20000).to_bytes(2, "big") * 2
    status, body, secs = post(port, chat(data_url(bytes(bomb))))
    check(f"a pixel bomb: 400 invalid_image in {secs:.2f} s, RSS {rss0:.0f} -> {rss_mb(server):.0f} MB",
          status == 400 and json.loads(body)["error"]["code"] == "invalid_image" and "20000" in body and
          rss_mb(server) < rss0 + 100, body)
    # A PNG whose IHDR claims 100000 x 100000 pixels: refused naming the pixel limit (stb_image gave
    # up on it with only "unknown image type").
    png = io.BytesIO()
    Image.new("RGB", (16, 16)).save(png, "PNG")
    png = bytearray(png.getvalue())
    png[16:24] = (100000).to_bytes(4, "big") * 2
    status, body, _ = post(port, chat("data:image/png;base64," + base64.b64encode(bytes(png)).decode()))
    check("a PNG bomb: 400 invalid_image naming the pixel limit", status == 400 and
          json.loads(body)["error"]["code"] == "invalid_image" and "over the limit" in body, body)
    status, body, _ = post(port, chat(data_url(jpeg[:len(jpeg) // 2])))
    check("a truncated JPEG: 400 invalid_image (never an answer about half an image)",
          status == 400 and json.loads(body)["error"]["code"] == "invalid_image", body)

    # Wrong JSON types: 400 with an OpenAI error, never a bare 500.
    for name, req in [("stream is a string", dict(chat(data_url(jpeg)), stream="yes")),
                      ("a text part's text is a number", {"model": "fpc-supervisor", "messages": [
                          {"role": "user", "content": [{"type": "image_url", "image_url": {"url": data_url(jpeg)}},
                                                       {"type": "text", "text": 5}]}]}),
                      ("messages is an object", {"model": "fpc-supervisor", "messages": {"role": "user"}}),
                      ("stream_options.include_usage is a list", dict(chat(data_url(jpeg)), stream=True,
                                                                      stream_options={"include_usage": [1]})),
                      ("max_tokens is 1e30", dict(chat(data_url(jpeg)), max_tokens=10 ** 30))]:
        status, body, _ = post(port, req)
        try:
            err = json.loads(body)["error"]
        except (ValueError, KeyError, TypeError):
            err = {}
        check(f"wrong type ({name}): 400 invalid_request_error", status == 400 and
              err.get("type") == "invalid_request_error", (status, body))

    # Bodies over --max-body: 413 from the Content-Length, before the body is read; 8 at once.
    big = [None] * 8

    def send_big(i):
        head = ("POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                f"Content-Length: {52 << 20}\r\n\r\n").encode()
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
                s.sendall(head)
                t0 = time.time()
                sent = 0
                s.settimeout(0.2)
                got = b""
                while time.time() - t0 < 10 and not got:
                    try:
                        s.sendall(b"{" * 65536)
                        sent += 65536
                    except (BrokenPipeError, ConnectionResetError, socket.timeout):
                        pass
                    try:
                        got = s.recv(4096)
                    except socket.timeout:
                        pass
                    except ConnectionResetError:
                        break
                big[i] = (got[:12], sent)
        except OSError as e:
            big[i] = (str(e).encode(), 0)

    threads = [threading.Thread(target=send_big, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    peak = rss_mb(server, "VmHWM")
    check(f"8 bodies of 52 MB at once: 413 each, {max(b[1] for b in big) >> 20} MB sent at most, "
          f"peak RSS {peak:.0f} MB", all(b[0].startswith(b"HTTP/1.1 413") for b in big) and peak < rss0 + 150, big)
    status, body, _ = post(port, b"{" * 5000000)
    check("one body over --max-body: 413", status == 413, (status, body[:200]))

    # Slow clients: 8 connections trickling a byte a second neither hold /health nor live past
    # --request-timeout (3 s).
    results = [None] * 8
    first = b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\n"
    slow = [threading.Thread(target=slow_client, args=(port, first, 12, results, i)) for i in range(8)]
    for t in slow:
        t.start()
    time.sleep(0.5)
    status, _, secs = get(port)
    check(f"/health beside 8 slow clients: 200 in {secs * 1000:.0f} ms", status == 200 and secs < 1.0, (status, secs))
    status, body, secs = post(port, chat(data_url(jpeg)))
    check(f"an answer beside 8 slow clients: 200 in {secs * 1000:.0f} ms", status == 200 and secs < 3.0, body)
    for t in slow:
        t.join()
    check(f"slow clients are dropped at the request deadline (after {', '.join(f'{r:.1f}' for r in results)} s)",
          all(isinstance(r, float) and 2.5 <= r <= 5.5 for r in results), results)
    # A websocket upgrade is refused: this server speaks plain HTTP.
    status, text, _ = raw_request(port, b"GET /v1/chat/completions HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n"
                                        b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                                        b"Sec-WebSocket-Version: 13\r\n\r\n")
    check("a websocket upgrade: 400", status == 400, text[:300])
    status, _, _ = raw_request(port, b"POST /v1/chat/completions HTTP/1.1\r\nHost: x\r\n"
                                     b"Transfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n")
    check("a chunked body: 411 (send a Content-Length)", status == 411, status)
    rss1 = rss_mb(server)
    check(f"RSS after all of it: {rss0:.0f} -> {rss1:.0f} MB", rss1 < rss0 + 100, (rss0, rss1))
    server.send_signal(signal.SIGTERM)
    check("SIGTERM stops the server", server.wait(timeout=20) == 0)

    # A full connection table: the next connection gets 503 at once; slots free at the deadline.
    env = dict(os.environ, FPC_TEST_KEY="s3cret")
    # (A deadline of 10 s: the checks below must finish before the idle connections' own, under ASan
    # beside other tests too; CI once saw 5 s run out on a loaded 2-core machine.)
    deadline = 10.0
    server, port = start(["serve-supervisor", "--port", "0", "--threads", "1", "--max-connections", "4",
                          "--request-timeout", str(deadline), "--api-key-env", "FPC_TEST_KEY"],
                         r"http://127\.0\.0\.1:(\d+)/v1", env=env)
    idle = [socket.create_connection(("127.0.0.1", port)) for _ in range(4)]
    t_idle = time.time()
    time.sleep(0.3)
    status, text, secs = get(port, "/v1/models")
    check(f"a 5th connection with 4 open: 503 in {secs * 1000:.0f} ms", status == 503 and secs < 1.0, text[:300])
    status, text, secs = get(port)
    check(f"a 5th connection with 4 open: /health still answers 200 ({secs * 1000:.0f} ms)", status == 200,
          text[:300])
    probes = [socket.create_connection(("127.0.0.1", port)) for _ in range(4)]
    # The server takes the probes' connections in its own time (under ASan beside another test, more
    # than 0.3 s once), and the /health probe just answered may hold its slot a moment longer, so that
    # one of the four got the 503 of a full table (on a loaded 2-core machine, CI): replace a probe the
    # server answered, and ask until all four are in, for at most 4 s, well before the idle ones' deadline.
    def answered(sock):
        try:
            return sock.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT) is not None
        except BlockingIOError:
            return False
        except OSError:
            return True

    end = time.time() + 4.0
    while True:
        time.sleep(0.2)
        for i, s in enumerate(probes):
            if answered(s):
                s.close()
                probes[i] = socket.create_connection(("127.0.0.1", port))
        status, text, _ = get(port)
        if status == 503 or time.time() > end:
            break
    since = time.time() - t_idle
    check(f"with the 4 probe slots held too: 503 at once ({since:.1f} s into the idle ones' {deadline:.0f} s)",
          status == 503, (since, text[:300]))
    for s in probes:
        s.close()
    time.sleep(max(0.0, t_idle + deadline + 0.5 - time.time()))
    status, _, _ = get(port)
    check("after the idle ones' deadline: 200", status == 200, status)
    for s in idle:
        s.close()

    # The API key.
    status, body, _ = post(port, chat(data_url(jpeg)))
    check("--api-key-env: no key, 401 invalid_api_key", status == 401 and
          json.loads(body)["error"]["code"] == "invalid_api_key", body)
    status, _, _ = post(port, chat(data_url(jpeg)), {"Authorization": "Bearer wrong!"})
    check("a wrong key: 401", status == 401)
    status, body, _ = post(port, chat(data_url(jpeg)), {"Authorization": "Bearer s3cret"})
    check("the key: 200", status == 200, body)
    status, _, _ = get(port, "/v1/models")
    check("GET /v1/models needs the key too", status == 401)
    status, _, _ = get(port, "/health")
    check("/health needs no key", status == 200)
    server.send_signal(signal.SIGTERM)
    server.wait(timeout=20)

    # fpc serve (openpi's websocket protocol): surplus and slow connections.
    serve, sport = start(["serve", "--chunk", "--port", "0", "--max-connections", "2", "--request-timeout", "2"],
                         r"ws://127\.0\.0\.1:(\d+)")
    held = [socket.create_connection(("127.0.0.1", sport)) for _ in range(2)]
    time.sleep(0.3)
    status, text, secs = get(sport, "/")
    check(f"fpc serve: a 3rd connection with 2 open: 503 in {secs * 1000:.0f} ms", status == 503, text[:200])
    status, text, secs = get(sport, "/healthz")
    check(f"fpc serve: a 3rd connection with 2 open: /healthz still answers 200", status == 200, text[:200])
    status, text, _ = raw_request(sport, b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                                         b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
    check("fpc serve: a websocket upgrade on a probe's slot: 503", status == 503, text[:200])
    t0 = time.time()
    held[0].settimeout(10)
    gone = held[0].recv(100) == b""
    check(f"fpc serve: a connection that never sends its upgrade is dropped after {time.time() - t0:.1f} s",
          gone and time.time() - t0 < 4)
    for s in held:
        s.close()
    time.sleep(0.2)
    status, _, _ = get(sport, "/healthz")
    check("fpc serve: then /healthz answers", status == 200, status)
    serve.send_signal(signal.SIGTERM)
    serve.wait(timeout=20)

    # fpc's OpenAI client against a server that trickles its answer, and one with an endless body:
    # eval's fail-safe fires within timeout x attempts, and nothing runs out of memory.
    class Hostile(http.server.BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *args):
            pass

        def do_POST(self):
            self.rfile.read(int(self.headers["Content-Length"]))
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            if self.server.kind == "trickle":
                self.send_header("Content-Length", "100000")
                self.end_headers()
                try:
                    for _ in range(100):
                        self.wfile.write(b" ")
                        self.wfile.flush()
                        time.sleep(1.5)
                except OSError:
                    pass
            else:
                self.send_header("Content-Length", str(3 << 30))
                self.end_headers()
                chunk = b" " * (1 << 20)
                try:
                    for _ in range(3 << 10):
                        self.wfile.write(chunk)
                except OSError:
                    pass

    tmp = tempfile.mkdtemp(prefix="fpc_limits_")
    for kind, expect in [("trickle", "deadline"), ("endless", "larger than")]:
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Hostile)
        httpd.kind = kind
        httpd.daemon_threads = True
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        out = os.path.join(tmp, kind)
        t0 = time.time()
        r = subprocess.run([FPC, "eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "openai", "--url",
                            f"http://127.0.0.1:{httpd.server_port}/v1", "--model", "m", "--timeout", "2",
                            "--retries", "1", "--on-failure", "fail-safe", "--tasks", "drawer", "--trials", "1",
                            "--configs", "fpc", "--out", out], capture_output=True, text=True, timeout=300)
        secs = time.time() - t0
        rows = [json.loads(x) for x in open(os.path.join(out, "episodes.jsonl"))] if r.returncode == 0 else []
        text = rows[0]["calls"][0]["text"] if rows and rows[0]["calls"] else ""
        check(f"a supervisor that {'trickles its answer' if kind == 'trickle' else 'streams a 3 GB body'}: "
              f"fail-safe stop in {secs:.1f} s ('{text[:80]}')", r.returncode == 0 and rows and rows[0]["stopped"] and
              expect in text and secs < 20, r.stderr[-2000:] + str(rows[:1]))
        httpd.shutdown()
finally:
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("serve limits tests passed")
