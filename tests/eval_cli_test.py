#!/usr/bin/python3
"""`fpc eval`, `fpc serve-supervisor` and the report as a user runs them: an eval against the
oracle, the openai backend against a real `fpc serve-supervisor` process over a socket, the
server killed, and report.html rendered by headless Chromium (Debian's chromium).
Usage: eval_cli_test.py PATH_TO_FPC SOURCE_DIR"""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zlib

FPC, SRC = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import peer_harness  # noqa: E402
failures = []


def check(name, cond, detail=""):
    if not cond:
        failures.append(f"{name}: {detail}")


def fpc(*args, timeout=600):
    return subprocess.run([FPC] + list(args), capture_output=True, text=True, timeout=timeout)


def png_pixels(path):
    """(width, height, distinct colours in a sample of rows) of an 8-bit RGB/RGBA PNG."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, w, h, ctype = 8, b"", 0, 0, 0
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, ctype = int.from_bytes(body[0:4], "big"), int.from_bytes(body[4:8], "big"), body[9]
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    bpp = 4 if ctype == 6 else 3
    stride = w * bpp + 1
    colours = set()
    for y in range(0, h, max(1, h // 50)):  # filter bytes ignored: a row's raw bytes still vary with content
        row = raw[y * stride + 1:(y + 1) * stride]
        colours.update(row[i:i + 3] for i in range(0, len(row), bpp * 7))
    return w, h, len(colours)


tmp = tempfile.mkdtemp(prefix="fpc_eval_cli_")
server = None
try:
    out = os.path.join(tmp, "oracle")
    r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "oracle", "--tasks", "pick_place,drawer",
            "--trials", "2", "--configs", "fpc,no-supervisor", "--perturb", "0.03:0.06", "--out", out, "--jobs", "2")
    check("eval oracle", r.returncode == 0 and "Table 3" in r.stdout and "report:" in r.stdout, r.stdout + r.stderr)
    res = json.load(open(os.path.join(out, "results.json"))) if r.returncode == 0 else {}
    check("configs", list(res.get("config_order", [])) == ["fpc", "no-supervisor", "no-supervisor+perturb",
                                                            "fpc+perturb"], res.get("config_order"))
    rows = open(os.path.join(out, "episodes.csv")).read().splitlines() if r.returncode == 0 else []
    check("csv", len(rows) == 1 + 2 * 2 * 4, len(rows))

    # fpc eval compare: pooled paired differences and the drop ratio across runs, here the same
    # run twice: each pair and the pool agree with the run's own results.json.
    cj = os.path.join(tmp, "compare.json")
    pair = out + ":fpc," + out + ":no-supervisor"
    r = fpc("eval", "compare", "--pair", pair, "--pair", pair, "--drop", out, "--drop", out, "--json", cj)
    cmp_ = json.load(open(cj)) if r.returncode == 0 else {}
    own = res.get("comparisons", {}).get("fpc vs no-supervisor", {})
    dd = res.get("disturbance_drop", {})
    check("eval compare: a pair is fpc eval's own comparison, the pool counts both",
          r.returncode == 0 and len(cmp_["pairs"]) == 2 and cmp_["pairs"][0]["pairs"] == own.get("pairs") == 4 and
          abs(cmp_["pairs"][0]["difference"] - own["difference"]) < 1e-12 and cmp_["pooled"]["pairs"] == 8 and
          abs(cmp_["pooled"]["difference"] - own["difference"]) < 1e-12 and "**pooled**" in r.stdout,
          r.stdout + r.stderr + str(cmp_))
    d = cmp_.get("disturbance_drop", {})
    check("eval compare --drop: the run's drops, their ratio and an interval",
          d.get("trials") == 8 and abs(d.get("fpc", 9) - dd.get("fpc", -9)) < 1e-12 and
          abs(d.get("no-supervisor", 9) - dd.get("no-supervisor", -9)) < 1e-12 and
          (d["ratio"] is None if dd.get("no-supervisor") == 0 else
           abs(d["ratio"] - dd["fpc"] / dd["no-supervisor"]) < 1e-12) and "drop under motion disturbance" in r.stdout,
          str(d) + str(dd))
    r = fpc("eval", "compare", "--pair", out + ":fpc," + out + ":mean")
    check("eval compare: a configuration the run lacks",
          r.returncode != 0 and "'mean'" in r.stderr and "episodes.jsonl" in r.stderr, r.stderr)
    r = fpc("eval", "compare", "--pair", out + ":fpc")
    check("eval compare: a pair needs two sides", r.returncode != 0 and "A_DIR:A_CONFIG,B_DIR:B_CONFIG" in r.stderr,
          r.stderr)
    r = fpc("eval", "compare", "--drop", os.path.join(tmp, "nowhere"))
    check("eval compare: a missing run", r.returncode != 0 and "nowhere" in r.stderr, r.stderr)

    na = os.path.join(tmp, "not_applicable")
    r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "oracle", "--tasks", "drawer",
            "--trials", "1", "--configs", "fpc,no-examples", "--out", na)
    res = json.load(open(os.path.join(na, "results.json"))) if r.returncode == 0 else {}
    check("no-examples is not run with a supervisor that never reads the prompt",
          res.get("config_order") == ["fpc"] and "no-examples" in res.get("not_applicable", {}) and
          "no-examples: not applicable" in r.stdout, r.stdout + r.stderr)

    # The cross-platform evaluation: a supervisor trained on drawer records only (its config names
    # the family), compared with the full one on a seen and an unseen family.
    cf = os.path.join(tmp, "cross_data")
    r = fpc("sim", "failures", "--task", "drawer", "--episodes", "2", "--camera", "wrist", "--out", cf, "--quiet")
    cm = os.path.join(tmp, "cross_model")
    r2 = fpc("train", "supervisor", "--data", cf, "--out", cm, "--steps", "5", "--batch", "8")
    check("cross model trained", r.returncode == 0 and r2.returncode == 0 and
          json.load(open(os.path.join(cm, "config.json")))["families"] == ["drawer"], r.stderr + r2.stderr)
    co = os.path.join(tmp, "cross")
    r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--tasks", "drawer,pick_place", "--trials", "2",
            "--configs", "fpc", "--cross-model", cm, "--out", co)
    res = json.load(open(os.path.join(co, "results.json"))) if r.returncode == 0 else {}
    x = res.get("cross_platform") or {}
    check("cross-platform table", r.returncode == 0 and res.get("config_order") == ["fpc", "no-supervisor", "fpc+cross"]
          and [(t["task"], t["seen"]) for t in x.get("tasks", [])] == [("drawer", True), ("pick_place", False)] and
          x["unseen"]["fpc+cross vs fpc"]["pairs"] == 2 and "cross-platform capability" in r.stdout and
          "paper Fig. 7 form" in open(os.path.join(co, "report.html")).read(), r.stdout + r.stderr)
    # a supervisor whose config.json names no families (as models trained before fpc recorded them)
    nf = os.path.join(tmp, "cross_model_no_families")
    shutil.copytree(cm, nf)
    config = json.load(open(os.path.join(nf, "config.json")))
    del config["families"]
    json.dump(config, open(os.path.join(nf, "config.json"), "w"))
    r = fpc("eval", "--policy", "expert", "--tasks", "drawer", "--trials", "1", "--configs", "fpc",
            "--cross-model", nf, "--out", os.path.join(tmp, "bad"))
    check("cross model without families", r.returncode != 0 and "names no task families" in r.stderr, r.stderr)

    # Views side by side: records of the wrist and third-person cameras in one image, a supervisor
    # trained on them (model.views 2), and the closed loop showing it the same composite (auto).
    vf = os.path.join(tmp, "views_data")
    r = fpc("sim", "failures", "--label", "pose", "--task", "pick_place", "--episodes", "2", "--camera",
            "wrist+image_0", "--out", vf, "--quiet")
    stats = json.load(open(os.path.join(vf, "stats.json"))) if r.returncode == 0 else {}
    first = json.loads(open(os.path.join(vf, "fpc_failure.jsonl")).readline()) if r.returncode == 0 else {}
    size = (0, 0)
    if first:
        with open(os.path.join(vf, first["images"][0]), "rb") as f:
            jpeg = f.read()
        sof = jpeg.find(b"\xff\xc0")
        size = (int.from_bytes(jpeg[sof + 7:sof + 9], "big"), int.from_bytes(jpeg[sof + 5:sof + 7], "big"))
    check("sim failures: views side by side", r.returncode == 0 and stats.get("camera") == "image_1+image_0" and
          size == (256, 128), f"{r.stderr} {stats.get('camera')} {size}")
    vm = os.path.join(tmp, "views_model")
    r = fpc("train", "supervisor", "--data", vf, "--out", vm, "--steps", "5", "--batch", "8")
    config = json.load(open(os.path.join(vm, "config.json"))) if r.returncode == 0 else {}
    check("supervisor on two views", r.returncode == 0 and config["camera"] == "image_1+image_0" and
          config["model"]["views"] == 2, r.stderr)
    vo = os.path.join(tmp, "views_eval")
    r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor-model", vm, "--tasks", "pick_place",
            "--trials", "1", "--configs", "fpc", "--out", vo)
    res = json.load(open(os.path.join(vo, "results.json"))) if r.returncode == 0 else {}
    check("eval with a two-view supervisor", r.returncode == 0 and
          res["options"]["supervisor_camera"] == "image_1+image_0" and
          res["configs"]["fpc"]["supervisor_calls_per_episode"] >= 1 and res["configs"]["fpc"]["supervisor_failures"] == 0,
          r.stdout + r.stderr)
    r = fpc("eval", "--policy", "expert", "--supervisor-model", vm, "--supervisor-camera", "wrist", "--tasks",
            "pick_place", "--trials", "1", "--configs", "fpc", "--out", os.path.join(tmp, "bad"))
    check("a two-view supervisor shown one view is refused", r.returncode != 0 and "image_1+image_0" in r.stderr,
          r.stderr)
    r = fpc("sim", "failures", "--task", "pick_place", "--episodes", "1", "--camera", "wrist+side", "--out",
            os.path.join(tmp, "bad"), "--quiet")
    check("an unknown view is refused", r.returncode != 0 and "wrist+side" in r.stderr, r.stderr)

    r = fpc("eval", "--policy", "expert", "--configs", "fpc+sideways", "--out", os.path.join(tmp, "bad"))
    check("bad config", r.returncode != 0 and "sideways" in r.stderr, r.stderr)
    r = fpc("eval", "--policy", os.path.join(tmp, "nowhere"), "--configs", "fpc", "--out", os.path.join(tmp, "bad"))
    check("bad policy", r.returncode != 0 and "nowhere" in r.stderr, r.stderr)

    # The openai backend against a real server process.
    server = subprocess.Popen([FPC, "serve-supervisor", "--model", os.path.join(SRC, "models", "supervisor"),
                               "--port", "0", "--threads", "1"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = server.stdout.readline()
    m = re.search(r"http://127\.0\.0\.1:(\d+)/v1", line)
    check("serve-supervisor starts", m is not None, line + (server.stderr.read() if m is None else ""))
    if m:
        url = f"http://127.0.0.1:{m.group(1)}/v1"
        out2 = os.path.join(tmp, "openai")
        r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "openai", "--url", url,
                "--tasks", "stack", "--trials", "2", "--configs", "fpc", "--out", out2)
        check("eval openai", r.returncode == 0, r.stdout + r.stderr)
        if r.returncode == 0:
            c = json.load(open(os.path.join(out2, "results.json")))["configs"]["fpc"]
            check("openai calls", c["supervisor_calls_per_episode"] >= 1 and c["supervisor_failures"] == 0, c)
        stuck = peer_harness.sigterm_and_wait(server)
        check("server stops on SIGTERM", stuck is None, stuck)
        server = None
        # The server is gone: fail-open finishes the episodes, fail-safe stops them.
        for policy, want_stopped in (("fail-open", 0), ("fail-safe", 2)):
            out3 = os.path.join(tmp, policy)
            t0 = time.time()
            r = fpc("eval", "--policy", "expert", "--fusion", "latest", "--supervisor", "openai", "--url", url,
                    "--timeout", "0.5", "--retries", "0", "--on-failure", policy, "--tasks", "stack", "--trials", "2",
                    "--configs", "fpc", "--out", out3)
            check(f"{policy} runs", r.returncode == 0, r.stderr)
            if r.returncode == 0:
                c = json.load(open(os.path.join(out3, "results.json")))["configs"]["fpc"]
                check(f"{policy} counted", c["supervisor_failures"] >= 2 and c["stopped"] == want_stopped, c)
                if policy == "fail-open":
                    check("fail-open finishes", c["average"]["task"]["rate"] == 1.0, c["average"])
            check(f"{policy} bounded", time.time() - t0 < 60, time.time() - t0)

    # The report in headless Chromium.
    chromium = shutil.which("chromium")
    check("chromium installed (scripts/setup.sh --all)", chromium is not None)
    if chromium and os.path.exists(os.path.join(out, "report.html")):
        shot = os.path.join(tmp, "report.png")
        r = subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                            "--window-size=1400,1800", f"--screenshot={shot}",
                            "file://" + os.path.join(out, "report.html")], capture_output=True, text=True, timeout=120)
        check("screenshot", os.path.exists(shot), r.stderr[-500:])
        if os.path.exists(shot):
            w, h, colours = png_pixels(shot)
            check("screenshot size", (w, h) == (1400, 1800), (w, h))
            check("report drew charts and tables", colours > 20, colours)
finally:
    if server:
        server.kill()
    shutil.rmtree(tmp, ignore_errors=True)

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("eval cli: ok")
