#!/usr/bin/env python3
"""Policy servers built on the real peer code, for policy_protocol_test.py and attack_test.py, run
on .venv's python (requirements.txt): openpi's own WebsocketPolicyServer (its server module is on
no registry: $FPC_PEERS or ../shared/peers) wrapping small Python policies, and REST servers with
OpenVLA's encoding (json_numpy, FastAPI, uvicorn, as vla-scripts/deploy.py) and CogACT's
(multipart images + json, Flask, as scripts/deploy.py). Usage: peer_servers.py KIND PORT LOG
where KIND is openpi-replay, openpi-slow, openpi-raise, openpi-shape, openpi-nan, openvla,
cogact or cogact-chunk, or one of the hostile answers of attack_test.py: openpi-rows (1,000,000 x 7
float64, 56 MB), openpi-unicode (a '<U1' actions array), openvla-deep and cogact-deep (a 2 MB JSON
answer nested 1,000,000 deep), openvla-rows (200,000 rows of JSON), openvla-big (a 70 MB answer); and
openpi-libero-replay (LiberoReplay: the LIBERO expert's recorded actions); openpi-keepalive: the replay
policy behind openpi's server with its websockets keepalive at 0.2 s (ping_interval and ping_timeout,
20 s each by default), which closes a connection whose client has not answered a ping, and logs
each connection; openpi-busy: the replay policy keeping the CPU busy $FPC_BUSY_MS (15) a call, as a
model would. Every request received is appended to LOG as one JSON line."""
import importlib.util
import json
import os
import sys
import time

import numpy as np

KIND, PORT, LOG = sys.argv[1], int(sys.argv[2]), sys.argv[3]
PEERS = os.environ.get("FPC_PEERS") or os.path.join(os.path.dirname(__file__), "..", "..", "shared", "peers")


def log(entry):
    with open(LOG, "a") as f:
        f.write(json.dumps(entry) + "\n")


def summary(obs):
    out = {}
    for k, v in obs.items():
        if isinstance(v, np.ndarray):
            out[k] = {"dtype": v.dtype.str, "shape": list(v.shape),
                      "values": v.tolist() if v.size <= 16 else None}
        else:
            out[k] = v
    return out


def replay_chunk(call):
    """A chunk of 8 small deltas whose values say which call made them: row k of call c moves
    (c % 5 - 2) mm in x and k * 0.1 mm in y; the gripper closes from call 6 on."""
    rows = []
    for k in range(8):
        rows.append([0.001 * (call % 5 - 2), 0.0001 * k, -0.0005, 0.0, 0.0, 0.002 * (call % 3 - 1), 1.0 if call >= 6 else 0.0])
    return np.array(rows, dtype=np.float32)


class Policy:
    def __init__(self):
        self.calls = 0

    def reset(self):
        pass

    def infer(self, obs):
        call = self.calls
        self.calls += 1
        log({"call": call, "obs": summary(obs)})
        if KIND == "openpi-slow":
            time.sleep(3.0)
        if KIND == "openpi-busy":  # a model's step: the CPU busy for FPC_BUSY_MS (bench/policy_latency.py)
            end = time.perf_counter() + float(os.environ.get("FPC_BUSY_MS", "15")) / 1000
            while time.perf_counter() < end:
                pass
        if KIND == "openpi-raise":
            raise RuntimeError("boom: the model ran out of memory")
        if KIND == "openpi-shape":
            return {"actions": np.zeros((16, 3), dtype=np.float32)}
        if KIND == "openpi-rows":
            return {"actions": np.zeros((1000000, 7), dtype=np.float64)}
        if KIND == "openpi-unicode":
            return {"actions": np.array(list("abcdefg" * 16), dtype="<U1").reshape(16, 7)}
        chunk = replay_chunk(call)
        if KIND == "openpi-nan" and call % 2 == 1:
            chunk[0, 0] = np.nan
        log({"call": call, "sent": chunk.tolist()})
        return {"actions": chunk}


class LiberoReplay:
    """openpi-libero-replay: the scripted expert's recorded LIBERO actions ($FPC_LIBERO_REPLAY: a
    JSON list of episodes, each a list of 7-d actions, in the order the harness runs them), as a
    policy would answer them: at the k-th call of an episode, the chunk of recorded actions k to
    k + 9 (the last repeated past the end). A new episode is seen when the end effector jumps more
    than 10 cm between calls (env.reset() between episodes; one control step moves it 5 cm at most)."""

    def __init__(self):
        self.episodes = json.load(open(os.environ["FPC_LIBERO_REPLAY"]))
        self.episode, self.k, self.last = -1, 0, None

    def reset(self):
        pass

    def infer(self, obs):
        pos = np.asarray(obs["observation/state"], dtype=np.float64)[:3]
        if self.last is None or np.linalg.norm(pos - self.last) > 0.10:
            self.episode, self.k = self.episode + 1, 0
        self.last = pos
        actions = self.episodes[min(self.episode, len(self.episodes) - 1)]
        rows = [actions[min(self.k + i, len(actions) - 1)] for i in range(10)]
        log({"episode": self.episode, "k": self.k, "state": pos.tolist(), "sent": rows[0]})
        self.k += 1
        return {"actions": np.array(rows, dtype=np.float64)}


def openpi():
    path = os.path.join(PEERS, "openpi", "src", "openpi", "serving", "websocket_policy_server.py")
    spec = importlib.util.spec_from_file_location("websocket_policy_server", path)
    server_module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(server_module)
    policy = LiberoReplay() if KIND == "openpi-libero-replay" else Policy()
    server_class = server_module.WebsocketPolicyServer
    if KIND == "openpi-keepalive":
        import functools
        import types

        # openpi leaves websockets' keepalive at its defaults; the same server, its timers shorter.
        real = server_module._server
        server_module._server = types.SimpleNamespace(
            **{k: getattr(real, k) for k in dir(real) if not k.startswith("__")})
        server_module._server.serve = functools.partial(real.serve, ping_interval=0.2, ping_timeout=0.2)

        class Logged(server_class):
            async def _handler(self, websocket):
                log({"connection": True})
                await super()._handler(websocket)

        server_class = Logged
    server = server_class(policy, host="127.0.0.1", port=PORT, metadata={"model": KIND})
    server.serve_forever()


def openvla():
    import json_numpy
    json_numpy.patch()
    import uvicorn
    from fastapi import FastAPI
    from fastapi.responses import JSONResponse, Response
    app = FastAPI()
    calls = [0]

    def act(payload: dict):
        image, instruction = payload["image"], payload["instruction"]
        log({"call": calls[0], "obs": {"image": {"dtype": image.dtype.str, "shape": list(image.shape)},
                                       "instruction": instruction, "unnorm_key": payload.get("unnorm_key")}})
        # Bridge conventions: deltas in metres and radians, gripper 1 = open (closes from call 6)
        action = np.array([0.002, -0.001, 0.0005, 0.01, 0.0, -0.02, 0.0 if calls[0] >= 6 else 1.0], dtype=np.float64)
        log({"call": calls[0], "sent": action.tolist()})
        calls[0] += 1
        if KIND == "openvla-deep":
            return Response(content=b"[" * 1000000 + b"]" * 1000000, media_type="application/json")
        if KIND == "openvla-big":  # past fpc's 64 MB answer cap
            return Response(content=b"[" + b"0.0, " * (14 << 20) + b"0.0]", media_type="application/json")
        if KIND == "openvla-rows":
            return Response(content=json.dumps([action.tolist()] * 200000).encode(), media_type="application/json")
        return JSONResponse(action)

    app.post("/act")(act)
    uvicorn.run(app, host="127.0.0.1", port=PORT, log_level="warning")


def cogact():
    from flask import Flask, Response, jsonify, request
    from PIL import Image
    app = Flask(__name__)
    calls = [0]

    @app.route("/api/inference", methods=["POST"])
    def inference():
        image = Image.open(request.files["images"])
        query = json.load(request.files["json"])
        w, h = image.size
        assert h < w, "Height should be less than width"  # CogACT's resize_image
        log({"call": calls[0], "obs": {"size": [w, h], "mode": image.mode, "query": query,
                                       "centre": np.asarray(image)[:, (w - h) // 2:(w - h) // 2 + h].shape}})
        rows = [[0.001 * (calls[0] % 3), 0.0, -0.001, 0.0, 0.0, 0.0, 0.0 if calls[0] >= 6 else 1.0]] * (
            5 if KIND == "cogact-chunk" else 1)
        log({"call": calls[0], "sent": rows})
        calls[0] += 1
        if KIND == "cogact-deep":
            return Response(b"{\"a\":" * 1000000 + b"1" + b"}" * 1000000, mimetype="application/json")
        return jsonify(rows if KIND == "cogact-chunk" else rows[0])

    app.run(host="127.0.0.1", port=PORT, debug=False)


if KIND.startswith("openpi"):
    openpi()
elif KIND.startswith("openvla"):
    openvla()
else:
    cogact()
