"""`import fpc` (pytest, on .venv's python; or wherever `pip install .` put it): CogACT's AdaptiveEnsembler and `fpc fuse` against
the module's ensemblers, a whole episode from Python against `fpc eval`, a Python-callable
policy, openpi's client driving `fpc serve` while fpc.sim steps the environment, and bad
arguments. Run with PYTHONPATH=build/python and FPC=build/fpc (ctest does). openpi's client is
requirements.txt's openpi-client; CogACT's ensembler is on no registry ($FPC_PEERS or
../shared/peers). A missing peer skips its test, and fails it under CI (CI=true)."""
import importlib.util
import json
import os
import re
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import fpc

FPC = os.environ["FPC"]
SRC = os.path.join(os.path.dirname(__file__), "..", "..")
PEERS = os.environ.get("FPC_PEERS") or os.path.join(SRC, "..", "shared", "peers")
COGACT = os.path.join(PEERS, "cogact", "sim_cogact", "adaptive_ensemble.py")
CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def missing_peer(message):
    """A peer is not there: skip, naming what to install; under CI a failure."""
    if CI:
        pytest.fail(f"{message} (CI=true: peers are required)")
    pytest.skip(message)


def cogact_ensembler():
    if not os.path.isfile(COGACT):
        missing_peer(f"no CogACT peer at {COGACT} (it is on no registry: set FPC_PEERS to a folder holding "
                     "cogact/sim_cogact/adaptive_ensemble.py, as ../shared/peers does)")
    spec = importlib.util.spec_from_file_location("adaptive_ensemble", COGACT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.AdaptiveEnsembler


@pytest.mark.parametrize("horizon,alpha", [(2, 0.1), (7, 0.1), (7, 0.0), (16, 2.0)])
def test_adaptive_matches_cogact(horizon, alpha):
    Ref = cogact_ensembler()
    rng = np.random.default_rng(horizon)
    ref, ours = Ref(horizon, alpha), fpc.AdaptiveEnsembler(horizon, alpha)
    for episode in range(2):
        ref.reset()
        ours.reset()
        for t in range(40):
            chunk = rng.normal(size=(16, 7))  # SimplerEnv: the model's [16, 7] unnormalised chunk
            np.testing.assert_allclose(ours.ensemble_action(chunk), ref.ensemble_action(chunk), rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", ["dual-stream", "latest", "mean", "no-decay", "act", "adaptive"])
def test_every_method_matches_fpc_fuse(method):
    rng = np.random.default_rng(3)
    chunks = [rng.normal(scale=0.02, size=(8, 7)) for _ in range(25)]
    for c in chunks:
        c[:, 6] = rng.random(8) > 0.5
    out = subprocess.run([FPC, "fuse", "--method", method, "--history", "5"], capture_output=True, text=True, check=True,
                         input="".join(json.dumps({"chunk": c.tolist()}) + "\n" for c in chunks))
    want = [json.loads(line)["action"] for line in out.stdout.splitlines()]
    ours = fpc.Ensembler(5, method)
    got = [ours.ensemble_action(c) for c in chunks]
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)


def run_python_episode(task, seed, supervisor):
    env = fpc.sim.make(task, seed=seed)
    controller = fpc.Controller("models/policy", supervisor)
    controller.reset(env.instruction, seed=seed)
    obs, info = env.reset()
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        action = controller.step(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        if controller.info["stop"]:
            break
    return info, steps, controller.log()


def eval_episodes(tmp_path, task, seed, configs="fpc"):
    out = tmp_path / "eval"
    subprocess.run([FPC, "eval", "--tasks", task, "--trials", "1", "--seed", str(seed), "--configs", configs, "--out",
                    str(out), "--sheets", "0"], check=True, capture_output=True)
    return [json.loads(line) for line in open(out / "episodes.jsonl")]


@pytest.mark.parametrize("task", ["drawer", "pick_place"])
def test_a_python_episode_is_fpc_evals(tmp_path, task):
    seed = 100000
    info, steps, log = run_python_episode(task, seed, fpc.Supervisor.embedded())
    [ref] = eval_episodes(tmp_path, task, seed)
    assert (info["success"], info["grasped"], steps) == (ref["success"], ref["grasped"], ref["steps"])
    assert [(c["step"], c["kind"], c["text"]) for c in log["calls"]] == \
        [(c["step"], c["kind"], c["text"]) for c in ref["calls"]]


def test_a_python_callable_supervisor(tmp_path):
    # The embedded supervisor behind a Python callable gives fpc eval's episode, call for call; a
    # callable that raises is a failing backend (fail-open: counted, the episode goes on).
    embedded = fpc.Supervisor.embedded()
    seen = []

    def ask(image, instruction, event):
        seen.append((image.shape, event))
        return embedded.ask_text(image, instruction, event)

    seed = 100000
    info, steps, log = run_python_episode("pick_place", seed, fpc.Supervisor.callable(ask, camera=embedded.camera))
    [ref] = eval_episodes(tmp_path, "pick_place", seed)
    assert (info["success"], steps) == (ref["success"], ref["steps"])
    assert [(c["step"], c["text"]) for c in log["calls"]] == [(c["step"], c["text"]) for c in ref["calls"]]
    assert len(seen) == len(log["calls"]) >= 1 and seen[0][0] == (128, 128, 3)

    def broken(image, instruction, event):
        raise KeyError("no oracle here")

    info, steps, log = run_python_episode("pick_place", seed, fpc.Supervisor.callable(broken))
    assert log["supervisor_failures"] == len(log["calls"]) >= 1 and not log["stopped"]
    assert "KeyError" in log["calls"][0]["text"] and "no oracle here" in log["calls"][0]["text"]
    with pytest.raises(RuntimeError, match="returned <class 'int'>, not the answer text"):
        fpc.Supervisor.callable(lambda *a: 3).ask_text(np.zeros((8, 8, 3), np.uint8), "open the drawer")


@pytest.mark.parametrize("small_step", [0.01, 0.05])
def test_the_controllers_step_sizes(small_step):
    # A close at the first step is a keyframe; the supervisor's "Move up. Small." adds small_step to dz.
    env = fpc.sim.make("drawer", seed=1)
    closing = lambda obs: np.tile([0, 0, 0, 0, 0, 0, 1.0], (4, 1))  # noqa: E731
    supervisor = fpc.Supervisor.callable(lambda image, instruction, event: "No. Move up. Small.")
    controller = fpc.Controller(closing, supervisor, fusion="latest", small_step=small_step, large_step=0.1)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    action = controller.step(obs)
    assert controller.info["keyframe"] and action[2] == pytest.approx(small_step) and action[6] == 0
    with pytest.raises(ValueError, match="small_step"):
        fpc.Controller(closing, None, small_step=-1.0)


def test_still_mode_and_settle_steps():
    # still: the policy's forward motion waits for the correction; settle_steps=1: a still step
    # with the gripper open and no question after each corrected No.
    env = fpc.sim.make("drawer", seed=1)
    forward_closing = lambda obs: np.tile([0.02, 0, 0, 0, 0, 0, 1.0], (4, 1))  # noqa: E731
    calls = []
    supervisor = fpc.Supervisor.callable(lambda image, instruction, event: calls.append(event) or "No. Move up. Small.")
    controller = fpc.Controller(forward_closing, supervisor, fusion="latest", correction_mode="still",
                                settle_steps=1)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    first = controller.step(obs)
    obs, *_ = env.step(first)
    second = controller.step(obs)
    assert first[0] == 0 and first[2] == pytest.approx(0.01) and first[6] == 0
    assert np.allclose(second[:6], 0) and second[6] == 0 and len(calls) == 1
    with pytest.raises(ValueError, match="settle_steps"):
        fpc.Controller(forward_closing, None, settle_steps=-1)
    with pytest.raises(ValueError, match="correction mode"):
        fpc.Controller(forward_closing, None, correction_mode="stil")


def test_lifted_correction_at_a_close():
    # lift=0.02 (correction_steps=1): a corrected No at a close moves up, across by the correction,
    # down, the policy's motion waiting and the gripper open, then asks again.
    env = fpc.sim.make("drawer", seed=1)
    forward_closing = lambda obs: np.tile([0.02, 0, 0, 0, 0, 0, 1.0], (4, 1))  # noqa: E731
    calls = []
    supervisor = fpc.Supervisor.callable(lambda image, instruction, event: calls.append(event) or "No. Move up. Small.")
    controller = fpc.Controller(forward_closing, supervisor, fusion="latest", lift=0.02)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    actions = []
    for _ in range(4):
        actions.append(controller.step(obs))
        obs, *_ = env.step(actions[-1])
    assert [a[2] for a in actions[:3]] == [pytest.approx(0.02), pytest.approx(0.01), pytest.approx(-0.02)]
    assert all(a[0] == 0 and a[6] == 0 for a in actions[:3]) and len(calls) == 2
    with pytest.raises(ValueError, match="lift"):
        fpc.Controller(forward_closing, None, correction_mode="paper", lift=0.02)
    with pytest.raises(ValueError, match="correction_steps"):
        fpc.Controller(forward_closing, None, correction_steps=0)


def test_the_added_triggers_by_keyword():
    # triggers="gripper,hesitation": a policy standing still with the gripper open is asked the close
    # question once the window (hesitation_steps) is still, then once per hesitation_cooldown steps;
    # log()["calls"] names the trigger of each call. A list works too; bad names and parameters are
    # a ValueError naming the keyword.
    env = fpc.sim.make("drawer", seed=1)
    still = lambda obs: np.zeros((4, 7))  # noqa: E731
    events = []
    supervisor = fpc.Supervisor.callable(lambda image, instruction, event: events.append(event) or "Yes.")
    controller = fpc.Controller(still, supervisor, fusion="latest", triggers="gripper,hesitation",
                                hesitation_steps=3, hesitation_cooldown=5)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    for _ in range(14):
        action = controller.step(obs)
        obs, *_ = env.step(action)
        assert action[6] == 0
    log = controller.log()
    assert [(c["step"], c["trigger"], c["event"]) for c in log["calls"]] == [
        (3, "hesitation", "close"), (8, "hesitation", "close"), (13, "hesitation", "close")]
    assert events == ["close"] * 3 and controller.info["supervisor_trigger"] == "hesitation"
    assert log["by_trigger"] == {"gripper": {"calls": 0, "nos": 0, "corrections": 0},
                                 "hesitation": {"calls": 3, "nos": 0, "corrections": 0}}
    paper = fpc.Controller(still, supervisor, fusion="latest", triggers=["gripper"])
    paper.reset(env.instruction)
    for _ in range(14):
        paper.step(obs)
    assert paper.log()["calls"] == [] and list(paper.log()["by_trigger"]) == ["gripper"]
    with pytest.raises(ValueError, match="unknown trigger 'bogus'"):
        fpc.Controller(still, None, triggers="gripper,bogus")
    with pytest.raises(ValueError, match="must name gripper"):
        fpc.Controller(still, None, triggers=["after-grasp"])
    with pytest.raises(ValueError, match="hesitation_steps"):
        fpc.Controller(still, None, triggers="gripper,hesitation", hesitation_steps=0)
    with pytest.raises(ValueError, match="after_grasp_steps"):
        fpc.Controller(still, None, after_grasp_steps=0)
    with pytest.raises(ValueError, match="hesitation-rule 'calm'"):
        fpc.Controller(still, None, hesitation_rule="calm")


def test_corrections_that_last_by_keyword():
    # regrasp=True: the policy closes at once (approved); after_grasp_steps=2 later the after-grasp
    # No opens the gripper in place (regrasp_open_steps), lifts it open (regrasp_lift_steps of
    # regrasp_lift), moves across by the correction, and the policy closes again (a keyframe,
    # asked). commit=True: a corrected No at the close moves across, then closes, not asked again.
    # log() counts both; paper mode, or regrasp without the after-grasp trigger, is a ValueError
    # naming the keyword.
    env = fpc.sim.make("drawer", seed=1)
    closing = lambda obs: np.tile([0.0, 0, 0, 0, 0, 0, 1.0], (4, 1))  # noqa: E731
    answers = iter(["Yes.", "No. Move left. Small.", "Yes."])
    supervisor = fpc.Supervisor.callable(lambda image, instruction, event: next(answers, "Yes."))
    controller = fpc.Controller(closing, supervisor, fusion="latest", triggers="gripper,after-grasp",
                                after_grasp_steps=2, regrasp=True, regrasp_open_steps=2, regrasp_lift=0.03,
                                regrasp_lift_steps=1)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    actions = []
    for _ in range(8):
        actions.append(controller.step(obs))
        obs, *_ = env.step(actions[-1])
    log = controller.log()
    assert [a[6] for a in actions] == [1, 1, 0, 0, 0, 0, 1, 1]
    assert actions[4][2] == pytest.approx(0.03) and actions[5][1] != 0 and actions[5][2] == 0
    assert [(c["step"], c["trigger"]) for c in log["calls"]] == [(0, "gripper"), (2, "after-grasp"), (6, "gripper")]
    assert log["regrasps"] == 1 and log["commits"] == 0 and log["keyframes"] == 2
    committing = fpc.Controller(closing, fpc.Supervisor.callable(lambda image, instruction, event: "No. Move left. "
                                                                 "Small."), fusion="latest", commit=True)
    committing.reset(env.instruction)
    obs, _ = env.reset()
    first, second = committing.step(obs), committing.step(obs)
    assert first[6] == 0 and first[1] != 0 and second[6] == 1 and np.allclose(second[:6], 0)
    assert committing.log()["commits"] == 1 and len(committing.log()["calls"]) == 1
    assert fpc.Controller(closing, None).log()["regrasps"] == 0
    with pytest.raises(ValueError, match="regrasp"):
        fpc.Controller(closing, None, correction_mode="paper", triggers="gripper,after-grasp", regrasp=True)
    with pytest.raises(ValueError, match="commit"):
        fpc.Controller(closing, None, correction_mode="paper", commit=True)
    with pytest.raises(ValueError, match="after-grasp"):
        fpc.Controller(closing, None, regrasp=True)
    with pytest.raises(ValueError, match="regrasp_open_steps"):
        fpc.Controller(closing, None, triggers="gripper,after-grasp", regrasp=True, regrasp_open_steps=0)
    with pytest.raises(ValueError, match="max_regrasps"):
        fpc.Controller(closing, None, max_regrasps=-1)


def test_failure_writer_writes_gen_datas_output(tmp_path):
    out = tmp_path / "records"
    w = fpc.FailureWriter(str(out))
    image = np.full((32, 32, 3), 90, np.uint8)
    w.add(image, "put the bowl on the plate", "close", [0.0, 0.0, -0.03, 0.0],
          fpc.parse_answer(fpc.render_delta(0.0, 0.0, -0.03, 0.0)), episode=0, step=12)
    w.add(image, "put the bowl on the plate", "open", [0.0, 0.0, 0.0, 0.0], fpc.parse_answer("Yes."), episode=0,
          step=40, file="a run")
    assert not (out / "fpc_failure.jsonl").exists()  # not until finish
    stats = w.finish({"kind": "test", "episodes": 1})
    lines = [json.loads(line) for line in open(out / "fpc_failure.jsonl")]
    assert stats["kind"] == "test" and stats["answers_no"] == 1 and stats["answers_yes"] == 1 and w.records == 2
    assert [r["messages"][1]["content"] for r in lines] == ["No. Move down. Small.", "Yes."]
    assert lines[0]["meta"]["event"] == "close" and lines[1]["meta"]["step"] == 40
    assert all((out / r["images"][0]).is_file() for r in lines)
    assert json.load(open(out / "stats.json"))["answers_no"] == 1
    with pytest.raises(RuntimeError, match="finished"):
        w.finish({})


def test_loading_the_models_sets_a_passive_openmp_wait_policy():
    # In a fresh interpreter (libgomp reads the variable once, when the learn module loads it):
    # unset -> fpc's PASSIVE; a user's value is kept.
    code = ("import ctypes, numpy as np, fpc; getenv = ctypes.CDLL(None).getenv; "
            "getenv.restype = ctypes.c_char_p; fpc.Supervisor.embedded()"
            ".ask_text(np.zeros((96, 96, 3), np.uint8), 'open the drawer'); print(getenv(b'OMP_WAIT_POLICY'))")
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    run = lambda e: subprocess.run([sys.executable, "-c", code], env=e, cwd=SRC, check=True,
                                   capture_output=True, text=True).stdout.strip()
    assert run(env) == "b'PASSIVE'"
    assert run({**env, "OMP_WAIT_POLICY": "ACTIVE"}) == "b'ACTIVE'"


def test_a_python_callable_policy():
    env = fpc.sim.make("drawer", seed=1)
    seen = []

    def policy(obs):
        seen.append(obs)
        chunk = np.zeros((4, 7))
        chunk[:, 2] = -0.004  # down 4 mm a step, gripper open
        return chunk

    controller = fpc.Controller(policy, None, fusion="latest", policy_cameras=["image_1"])
    controller.reset(env.instruction)
    obs, _ = env.reset()
    z0 = obs["state"][2]
    for _ in range(5):
        action = controller.step(obs)
        obs, *_ = env.step(action)
    assert np.allclose(action, [0, 0, -0.004, 0, 0, 0, 0])
    assert len(seen) == 5 and seen[0]["image_1"].shape == (128, 128, 3) and seen[0]["instruction"] == env.instruction
    assert obs["state"][2] < z0 - 0.01


def test_a_two_view_supervisor(tmp_path):
    # A supervisor trained on the wrist and third-person views side by side: the controller asks
    # for both cameras and shows it the composite (an answer that parses at every keyframe).
    data, model = str(tmp_path / "views"), str(tmp_path / "model")
    subprocess.run([FPC, "sim", "failures", "--label", "pose", "--task", "drawer", "--episodes", "1", "--camera",
                    "wrist+image_0", "--out", data, "--quiet"], check=True)
    subprocess.run([FPC, "train", "supervisor", "--data", data, "--out", model, "--steps", "3", "--batch", "4"],
                   check=True, capture_output=True)
    supervisor = fpc.Supervisor.embedded(model)
    assert supervisor.camera == "image_1+image_0"

    def close(obs):
        chunk = np.zeros((4, 7))
        chunk[:, 6] = 1.0  # close at once: a keyframe
        return chunk

    controller = fpc.Controller(close, supervisor, fusion="latest", policy_cameras=["image_1"])
    assert sorted(controller.cameras) == ["image_0", "image_1"]
    env = fpc.sim.make("drawer", seed=1)
    controller.reset(env.instruction)
    obs, _ = env.reset()
    for _ in range(3):
        obs, *_ = env.step(controller.step(obs))
    log = controller.log()
    assert len(log["calls"]) >= 1 and log["supervisor_failures"] == 0, log["calls"]
    assert all(c["kind"] != "malformed" for c in log["calls"])


def test_openpi_client_drives_fpc_serve_in_closed_loop(tmp_path):
    try:
        from openpi_client import websocket_client_policy
    except ImportError as e:
        missing_peer(f"{sys.executable} cannot import openpi_client ({e}): run scripts/setup.sh, which installs "
                     "requirements.txt into .venv")
    server = subprocess.Popen([FPC, "serve", "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        port = int(re.search(r" on ws://127\.0\.0\.1:(\d+)", server.stdout.readline()).group(1))
        seed = 100000
        env = fpc.sim.make("drawer", seed=seed)
        obs, info = env.reset()
        client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", port)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            request = {"observation/image": obs["image_0"], "observation/wrist_image": obs["image_1"],
                       "observation/state": obs["state"], "prompt": obs["prompt"],
                       "fpc/commanded_position": np.array(obs["commanded_position"]),
                       "fpc/workspace": np.array(obs["workspace"])}
            if steps == 0:
                request["fpc/seed"] = seed
            action = client.infer(request)["actions"][0]
            obs, reward, terminated, truncated, info = env.step(action)
            steps += 1
        [ref] = eval_episodes(tmp_path, "drawer", seed)
        assert (info["success"], steps) == (ref["success"], ref["steps"])
    finally:
        server.kill()
        server.wait()


def test_a_remote_policy_survives_the_servers_keepalive_closing_an_idle_connection(tmp_path):
    """fpc's openpi client runs its I/O only inside a call, so while a program does something
    else for longer than the server's keepalive no ping is answered and openpi's server closes the
    connection: the next call opens another one, without a failed attempt (retries 0 here)."""
    server_py = os.path.join(SRC, "tests", "peer_servers.py")
    if not os.path.isfile(os.path.join(PEERS, "openpi", "src", "openpi", "serving", "websocket_policy_server.py")):
        missing_peer(f"no openpi server module under {PEERS} (it is on no registry: set FPC_PEERS)")
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    log = tmp_path / "server.jsonl"
    server = subprocess.Popen([sys.executable, server_py, "openpi-keepalive", str(port), str(log)],
                              env={**os.environ, "FPC_PEERS": PEERS}, stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            try:
                socket.create_connection(("127.0.0.1", port), 0.2).close()
                break
            except OSError:
                time.sleep(0.05)
        c = fpc.Controller(f"ws://127.0.0.1:{port}", policy_spec="fpc", fusion="latest", policy_retries=0,
                           policy_timeout=5.0)
        c.reset("pick up the red block")
        rng = np.random.default_rng(0)
        obs = {cam: rng.integers(0, 255, (64, 64, 3), dtype=np.uint8) for cam in c.cameras}
        obs["state"] = np.zeros(7)
        c.step(obs)
        time.sleep(1.5)  # several keepalive periods: the server gives up on the connection
        for _ in range(3):
            c.step(obs)
        lines = [json.loads(x) for x in log.read_text().splitlines()]
        assert sum("connection" in x for x in lines) == 2, lines
        assert sum("obs" in x for x in lines) == 4
        assert c.log()["policy_failures"] == 0
    finally:
        server.kill()
        server.wait()


def test_bad_arguments_raise_value_error():
    e = fpc.DualStreamEnsembler(4)
    with pytest.raises(ValueError, match="cur_action"):
        e.ensemble_action(np.zeros(7))
    with pytest.raises(ValueError, match="cur_action"):
        e.ensemble_action(np.zeros((16, 6)))
    with pytest.raises(ValueError, match="cur_action"):
        e.ensemble_action("sixteen rows")
    e.ensemble_action(np.zeros((16, 7)))
    with pytest.raises(ValueError, match="rows"):
        e.ensemble_action(np.zeros((8, 7)))
    with pytest.raises(ValueError, match="pred_action_horizon"):
        fpc.DualStreamEnsembler(0)
    with pytest.raises(ValueError, match="action"):
        fpc.correct(np.zeros(3), fpc.parse_answer("Yes."))
    with pytest.raises(ValueError, match="Move sideways|sideways|direction"):
        fpc.parse_answer("No. Move sideways. Large.")
    env = fpc.sim.make("drawer", seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step([0.1, 0.2])
    controller = fpc.Controller(lambda obs: np.zeros((4, 7)), None, policy_cameras=["image_1"])
    controller.reset("open the drawer")
    with pytest.raises(ValueError, match="image_1"):
        controller.step({"state": np.zeros(7)})
    with pytest.raises(ValueError, match="image_1"):
        controller.step({"image_1": np.zeros((8, 8, 3), np.float32), "state": np.zeros(7)})
    bad = fpc.Controller(lambda obs: np.zeros((4, 3)), None, policy_cameras=["image_1"])
    bad.reset("open the drawer")
    with pytest.raises(ValueError, match="policy's return value"):
        bad.step({"image_1": np.zeros((8, 8, 3), np.uint8), "state": np.zeros(7)})
    with pytest.raises(ValueError, match="task"):
        fpc.sim.make("juggle")
    # What the safety layer cannot bound with is refused, and a chunk has at most 4096 rows.
    ok = fpc.Controller(lambda obs: np.zeros((4, 7)), None, policy_cameras=["image_1"])
    ok.reset("open the drawer")
    obs = {"image_1": np.zeros((8, 8, 3), np.uint8), "state": np.zeros(7)}
    with pytest.raises(ValueError, match="commanded_position"):
        ok.step(dict(obs, commanded_position=[np.inf, 0, 0]))
    with pytest.raises(ValueError, match="workspace"):
        ok.step(dict(obs, workspace=[[1, 1, 1], [-1, -1, -1]]))
    far = ok.step(dict(obs, workspace=[[5, 5, 5], [6, 6, 6]]))
    assert np.all(np.abs(far[:3]) <= 0.1 + 1e-12), far
    huge = fpc.Controller(lambda obs: np.zeros((5000, 7)), None, policy_cameras=["image_1"])
    huge.reset("open the drawer")
    with pytest.raises(ValueError, match="4096"):
        huge.step(obs)


def test_language_pieces():
    assert fpc.render_delta(0.0, 0.0, 0.2, 0.0) == "No. Move up. Large."
    a = fpc.parse_answer("no. move LEFT. small.")
    assert not a.approve and a.axes == {"y": (1, "small")} and fpc.render_answer(a) == "No. Move left. Small."
    np.testing.assert_allclose(fpc.correct(np.zeros(7), a), [0, 0.01, 0, 0, 0, 0, 0])
    t = fpc.Trigger()
    assert [t.update(g) for g in [0, 0, 1, 1, 0]] == [False, False, True, False, True]
    assert "close its gripper" in fpc.prompt("pick up the red block", "close")


def test_cmake_install_into_a_prefix(tmp_path):
    build = os.environ.get("FPC_BUILD")
    if not build:
        pytest.skip("FPC_BUILD is not set")
    subprocess.run(["cmake", "--install", build, "--prefix", str(tmp_path)], check=True, capture_output=True)
    [site] = [str(p.parent) for p in tmp_path.glob("lib/python3*/dist-packages/fpc/__init__.py")]
    models = os.path.abspath(os.path.join(SRC, "models", "supervisor"))
    code = ("import fpc, numpy as np; assert fpc.__file__.startswith(%r); "
            "e = fpc.DualStreamEnsembler(4); e.ensemble_action(np.zeros((16, 7))); "
            "s = fpc.Supervisor.embedded(%r); print(s.ask_text(np.zeros((96, 96, 3), np.uint8), 'open the drawer'))"
            % (site, models))
    env = dict(os.environ, PYTHONPATH=os.path.dirname(site))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(("Yes.", "No."))
