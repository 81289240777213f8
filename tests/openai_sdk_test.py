#!/usr/bin/env python3
"""The supervisor path for real VLMs, against the official OpenAI Python SDK (PyPI's openai 3.x from
requirements.txt, on .venv's python): the SDK against `fpc serve-supervisor` (models, vision,
streaming, strict response types, errors), `fpc eval-supervisor --backend openai` against it giving
the embedded backend's scores, the model-name discovery, the camera refusal, and backoff on 429 from
a test server. Usage: openai_sdk_test.py PATH_TO_FPC SOURCE_DIR. Exit 77 (skipped) without the SDK,
1 under CI (peer_harness)."""
import base64
import http.client
import http.server
import io
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

FPC, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402

peer_harness.use_peers(("openai", "pydantic", "PIL"))
import openai  # noqa: E402
from openai.types import Model  # noqa: E402
from openai.types.chat import ChatCompletion, ChatCompletionChunk  # noqa: E402
from PIL import Image  # noqa: E402


class Raw:
    """A plain HTTP answer (status_code, headers with lower-case names, text, json())."""

    def __init__(self, status, headers, body):
        self.status_code, self.headers, self.content = status, headers, body
        self.text = body.decode("utf-8", "replace")

    def json(self):
        return json.loads(self.text)


def raw_http(method, url, json_body=None, content=None, timeout=60):
    """One request on a fresh connection, outside the SDK (the standard library's http.client)."""
    u = urllib.parse.urlsplit(url)
    body = json.dumps(json_body).encode() if json_body is not None else content
    headers = {"Content-Type": "application/json"} if json_body is not None else {}
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=timeout)
    try:
        conn.request(method, u.path, body=body, headers=headers)
        r = conn.getresponse()
        return Raw(r.status, {k.lower(): v for k, v in r.getheaders()}, r.read())
    finally:
        conn.close()


failures, procs = [], []


def check(name, cond, detail=""):
    print(("ok   " if cond else "FAIL ") + name, flush=True)
    if not cond:
        failures.append(f"{name}: {str(detail)[:3000]}")


def strict(model, data):
    """Validates `data` with the SDK's own pydantic model (v1 or v2)."""
    return model.model_validate(data) if hasattr(model, "model_validate") else model.parse_obj(data)


def fpc(*args, env=None, timeout=600):
    return subprocess.run([FPC] + [str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=env)


tmp = tempfile.mkdtemp(prefix="fpc_openai_sdk_")
try:
    data = os.path.join(tmp, "wrist")
    r = fpc("sim", "failures", "--task", "all", "--episodes", "2", "--seed", "7000", "--camera", "wrist",
            "--out", data, "--quiet")
    check("sim failures (wrist)", r.returncode == 0, r.stderr)
    records = [json.loads(line) for line in open(os.path.join(data, "fpc_failure.jsonl"))]
    rec = records[0]
    prompt = rec["messages"][0]["content"].replace("<image>", "", 1)
    jpeg = open(os.path.join(data, rec["images"][0]), "rb").read()
    url_jpeg = "data:image/jpeg;base64," + base64.b64encode(jpeg).decode()

    server = subprocess.Popen([FPC, "serve-supervisor", "--port", "0", "--threads", "1"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    procs.append(server)
    m = re.search(r"(http://127\.0\.0\.1:\d+/v1)", server.stdout.readline())
    base = m.group(1)
    client = openai.OpenAI(base_url=base, api_key="unused", max_retries=0)

    models = client.models.list()
    check("models.list", [x.id for x in models.data] == ["fpc-supervisor"], models)
    raw_models = raw_http("GET", base + "/models").json()
    strict(Model, raw_models["data"][0])
    check("a model validates strictly (created, owned_by)", isinstance(raw_models["data"][0]["created"], int))

    def ask(content, **kw):
        return client.chat.completions.create(model="fpc-supervisor", messages=[{"role": "user", "content": content}],
                                              **kw)

    vision = [{"type": "image_url", "image_url": {"url": url_jpeg}}, {"type": "text", "text": prompt}]
    c1 = ask(vision, temperature=0, max_tokens=64)
    answer = c1.choices[0].message.content
    check(f"a vision request: '{answer}'", answer.startswith("Yes.") or answer.startswith("No."), c1)
    raw = raw_http("POST", base + "/chat/completions", json_body={"model": "fpc-supervisor", "messages": [
        {"role": "user", "content": vision}]}).json()
    strict(ChatCompletion, raw)
    c2 = ask(vision)
    check("ids differ, usage counted", c1.id != c2.id and c1.usage.total_tokens > 0 and
          c1.usage.completion_tokens == len(answer.split()), (c1.id, c2.id, c1.usage))

    chunks = list(ask(vision, stream=True, stream_options={"include_usage": True}))
    text = "".join(ch.choices[0].delta.content or "" for ch in chunks if ch.choices)
    check("streaming: the chunks join to the answer, usage last", text == answer and chunks[-1].usage is not None and
          chunks[-2].choices[0].finish_reason == "stop", [ch.model_dump() if hasattr(ch, "model_dump") else ch.dict()
                                                          for ch in chunks])
    sse = raw_http("POST", base + "/chat/completions", json_body={"model": "fpc-supervisor", "stream": True, "messages": [
        {"role": "user", "content": vision}]})
    events = [line[6:] for line in sse.text.splitlines() if line.startswith("data: ")]
    for e in events[:-1]:
        strict(ChatCompletionChunk, json.loads(e))
    check("server-sent events end with [DONE]", sse.headers["content-type"].startswith("text/event-stream") and
          events[-1] == "[DONE]", sse.text[:500])

    cut = prompt.index(" Should")
    split = [{"type": "image_url", "image_url": {"url": url_jpeg}}, {"type": "text", "text": prompt[:cut]},
             {"type": "text", "text": prompt[cut:]}]
    check("text parts are joined in order", ask(split).choices[0].message.content == answer)

    pixels = Image.open(io.BytesIO(jpeg)).convert("RGB")
    png = io.BytesIO()
    pixels.save(png, "PNG")
    url_png = "data:image/png;base64," + base64.b64encode(png.getvalue()).decode()
    check("a PNG of the same pixels gets the same answer",
          ask([{"type": "image_url", "image_url": {"url": url_png}}, {"type": "text", "text": prompt}])
          .choices[0].message.content == answer)
    cmyk = io.BytesIO()
    pixels.convert("CMYK").save(cmyk, "JPEG", quality=95)
    url_cmyk = "data:image/jpeg;base64," + base64.b64encode(cmyk.getvalue()).decode()
    out = ask([{"type": "image_url", "image_url": {"url": url_cmyk}}, {"type": "text", "text": prompt}])
    check("a CMYK JPEG decodes", out.choices[0].message.content.split(".")[0] in ("Yes", "No"))

    c3 = ask(vision, n=2, max_tokens=1)
    check("n = 2 and max_tokens = 1 (finish_reason length)", len(c3.choices) == 2 and
          c3.choices[0].finish_reason == ("length" if len(answer.split()) > 1 else "stop") and
          len(c3.choices[1].message.content.split()) == 1, c3)

    def error_of(call):
        try:
            call()
        except openai.APIStatusError as e:
            return e
        return None

    e = error_of(lambda: client.chat.completions.create(model="gpt-4o", messages=[{"role": "user", "content": vision}]))
    check("a model it does not serve: NotFoundError model_not_found",
          isinstance(e, openai.NotFoundError) and e.code == "model_not_found" and "fpc-supervisor" in e.message, e)
    e = error_of(lambda: ask("Is the sky blue?"))
    check("text only: BadRequestError image_required", isinstance(e, openai.BadRequestError) and
          e.code == "image_required" and e.param == "messages", e)
    e = error_of(lambda: ask([{"type": "image_url", "image_url": {"url": "http://example.com/a.png"}},
                              {"type": "text", "text": prompt}]))
    check("remote image URLs are refused with a clear code", isinstance(e, openai.BadRequestError) and
          e.code == "remote_image_disabled", e)
    e = error_of(lambda: ask(vision, temperature=5))
    check("temperature out of range: BadRequestError param temperature", isinstance(e, openai.BadRequestError) and
          e.param == "temperature", e)
    nf = raw_http("POST", base.replace("/v1", "") + "/v2/nothing", json_body={})
    check("an unknown route: 404 with a JSON error", nf.status_code == 404 and nf.json()["error"]["code"] == "not_found",
          nf.text)
    opt = raw_http("OPTIONS", base + "/chat/completions")
    check("OPTIONS: 204 with Allow", opt.status_code == 204 and "POST" in opt.headers.get("allow", ""), opt.headers)
    try:  # refused from its Content-Length; a client still writing may see the close before the 413
        big = raw_http("POST", base + "/chat/completions", content=b"x" * (17 << 20)).status_code
    except (OSError, http.client.HTTPException) as e:
        big = type(e).__name__
    check(f"a body over --max-body (16 MB) is refused ({big}), and the server goes on",
          big in (413, "BrokenPipeError", "ConnectionResetError", "RemoteDisconnected") and
          raw_http("GET", base.replace("/v1", "") + "/health").status_code == 200, big)

    # fpc eval-supervisor: openai against the server = embedded, record for record.
    emb = fpc("eval-supervisor", "--data", data, "--out", os.path.join(tmp, "embedded.json"))
    rem = fpc("eval-supervisor", "--backend", "openai", "--url", base, "--concurrency", "4", "--camera", "image_1",
              "--data", data, "--out", os.path.join(tmp, "openai.json"))
    check("eval-supervisor embedded and openai", emb.returncode == 0 and rem.returncode == 0, emb.stderr + rem.stderr)
    if emb.returncode == 0 and rem.returncode == 0:
        a, b = json.load(open(os.path.join(tmp, "embedded.json"))), json.load(open(os.path.join(tmp, "openai.json")))
        # the same scores; ROC-AUC only where the backend gives a probability of No (the embedded
        # supervisor's head), not from a served model's text
        sa, sb = dict(a["supervisor"]), dict(b["supervisor"])
        auc_a, auc_b = sa.pop("roc_auc", "missing"), sb.pop("roc_auc", "missing")
        check("ROC-AUC from the embedded supervisor's p(No), none from the served text",
              isinstance(auc_a, float) and 0 <= auc_a <= 1 and auc_b is None, (auc_a, auc_b))
        check("the same scores", sa == sb and b["failed_requests"] == 0 and
              b["model"] == "fpc-supervisor", (a["supervisor"], b["supervisor"], b["model"]))
        aa = [json.loads(x)["answer"] for x in open(os.path.join(tmp, "embedded.jsonl"))]
        bb = [json.loads(x)["answer"] for x in open(os.path.join(tmp, "openai.jsonl"))]
        check(f"the same answer for each of the {len(aa)} records", aa == bb and len(aa) == len(records))
    r = fpc("eval-supervisor", "--backend", "openai", "--url", base, "--model", "qwen2.5-vl-7b", "--data", data,
            "--out", os.path.join(tmp, "wrong.json"))
    check("a wrong --model stops with the served names", r.returncode != 0 and "qwen2.5-vl-7b" in r.stderr and
          "fpc-supervisor" in r.stderr, r.stderr)
    r = fpc("eval-supervisor", "--backend", "openai", "--url", base, "--camera", "image_0", "--data", data,
            "--out", os.path.join(tmp, "cam.json"))
    check("records of another camera than the served model's are refused", r.returncode != 0 and "image_0" in r.stderr,
          r.stderr)
    check("the refused run wrote nothing", not os.path.exists(os.path.join(tmp, "cam.json")))
    stuck = peer_harness.sigterm_and_wait(server)
    check("serve-supervisor stops on SIGTERM", stuck is None, stuck)

    # Remote image URLs when allowed: fetched and decoded like a data URL.
    class Files(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_GET(self):
            self.send_response(200)
            self.send_header("Content-Type", "image/png")
            self.send_header("Content-Length", str(len(png.getvalue())))
            self.end_headers()
            self.wfile.write(png.getvalue())

    files = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Files)
    threading.Thread(target=files.serve_forever, daemon=True).start()
    remote = subprocess.Popen([FPC, "serve-supervisor", "--port", "0", "--threads", "1", "--allow-remote-images"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=dict(os.environ, FPC_SUPERVISOR_API_KEY="sk-test"))
    procs.append(remote)
    rbase = re.search(r"(http://127\.0\.0\.1:\d+/v1)", remote.stdout.readline()).group(1)
    e = error_of(lambda: openai.OpenAI(base_url=rbase, api_key="sk-wrong", max_retries=0).models.list())
    check("with FPC_SUPERVISOR_API_KEY set, a wrong key: AuthenticationError", isinstance(e, openai.AuthenticationError)
          and e.code == "invalid_api_key", e)
    rc = openai.OpenAI(base_url=rbase, api_key="sk-test", max_retries=0)
    got = rc.chat.completions.create(model="fpc-supervisor", messages=[{"role": "user", "content": [
        {"type": "image_url", "image_url": {"url": f"http://127.0.0.1:{files.server_port}/frame.png"}},
        {"type": "text", "text": prompt}]}]).choices[0].message.content
    check("--allow-remote-images: an http:// image URL is fetched", got == answer, got)
    stuck = peer_harness.sigterm_and_wait(remote)
    check("serve-supervisor stops on SIGTERM after fetching an image", stuck is None, stuck)
    files.shutdown()

    # Backoff on 429: a server that answers 429 twice (Retry-After: 0.3), then the answer.
    seen = []

    class Busy(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_GET(self):
            body = json.dumps({"object": "list", "data": [{"id": "busy-vlm", "object": "model", "created": 0,
                                                            "owned_by": "test"}]}).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self):
            req = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            seen.append((time.time(), req))
            if len(seen) <= 2:
                body = b'{"error": {"message": "rate limited", "type": "rate_limit", "param": null, "code": null}}'
                self.send_response(429)
                self.send_header("Retry-After", "0.3")
            else:
                body = json.dumps({"id": "x", "object": "chat.completion", "created": 0, "model": "busy-vlm",
                                   "choices": [{"index": 0, "finish_reason": "stop", "message": {
                                       "role": "assistant", "content": None, "reasoning_content": "Yes."}}]}).encode()
                self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Busy)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    one = os.path.join(tmp, "one")
    os.makedirs(os.path.join(one, os.path.dirname(rec["images"][0])), exist_ok=True)
    with open(os.path.join(one, "fpc_failure.jsonl"), "w") as f:
        f.write(json.dumps(rec) + "\n")
    with open(os.path.join(one, rec["images"][0]), "wb") as f:
        f.write(jpeg)
    r = fpc("eval-supervisor", "--backend", "openai", "--url", f"http://127.0.0.1:{httpd.server_port}/v1",
            "--retries", "3", "--data", one, "--out", os.path.join(tmp, "busy.json"))
    gaps = [b[0] - a[0] for a, b in zip(seen, seen[1:])]
    check(f"429 twice, then the answer: retried after Retry-After (gaps {', '.join(f'{g:.2f}' for g in gaps)} s)",
          r.returncode == 0 and len(seen) == 3 and all(g >= 0.29 for g in gaps), r.stdout + r.stderr)
    res = json.load(open(os.path.join(tmp, "busy.json"))) if r.returncode == 0 else {}
    check("the model from GET /v1/models; a null content with reasoning_content is read",
          seen and seen[0][1]["model"] == "busy-vlm" and res.get("failed_requests") == 0 and
          res.get("supervisor", {}).get("unparsable") == 0, res)
    check("max_completion_tokens is sent", seen and seen[0][1].get("max_completion_tokens") == 64, seen[:1])
    httpd.shutdown()

    # A 500 whose body is cut inside a UTF-8 character (and holds 0xFF) fails the call, never the writer.
    class Broken(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass

        def do_POST(self):
            self.rfile.read(int(self.headers["Content-Length"]))
            body = b"\xff internal error \xc3"
            self.send_response(500)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

    broken = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Broken)
    threading.Thread(target=broken.serve_forever, daemon=True).start()
    out = os.path.join(tmp, "broken")
    r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "openai", "--url",
            f"http://127.0.0.1:{broken.server_port}/v1", "--model", "m", "--retries", "0", "--tasks", "drawer",
            "--trials", "1", "--configs", "fpc", "--out", out)
    rows = [json.loads(x) for x in open(os.path.join(out, "episodes.jsonl"))] if r.returncode == 0 else []
    check("a 500 with broken UTF-8: counted as a failure, the results written", r.returncode == 0 and rows and
          rows[0]["supervisor_failures"] > 0 and "\ufffd" in rows[0]["calls"][0]["text"], r.stderr)
    broken.shutdown()
finally:
    peer_harness.kill_all(procs)

peer_harness.finish(failures, "openai sdk tests passed")
