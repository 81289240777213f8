"""`failures`: the supervisor's training data from the policy's own LIBERO rollouts, each keyframe
labelled by the oracle, in gen-data's format.
"""
import os
import pathlib

from .checks import LiberoError, check_numbers, first_line, parse_range
from .env import MAX_STEPS, load_suite, make_env, scene_seed
from .loop import ExpertPolicy, check_loop, draw_only_what_it_reads, run_controller_episode
from .oracle import LiberoOracle
from .report import Progress
from .settings import loop_settings


def failures_command(args):
    """The supervisor's training data from the policy's own LIBERO rollouts (the LIBERO side of `fpc
    sim failures --policy --label pose`): fpc.Controller runs the policy with LiberoOracle in the
    supervisor's seat, and each keyframe the loop reaches is a record: the supervisor camera's
    image, Yes, or No with the oracle's correction. Keyframes whose correction is Large (over 10
    cm: a far miss, another object) are not recorded (stats.json dropped_large), as in fpc's sim;
    the rollout still goes on with the oracle's answer. Output in gen-data's format."""
    import fpc
    suite = load_suite(args.suite)
    tasks = parse_range(args.tasks, suite.n_tasks, "tasks")
    max_steps = args.max_steps or MAX_STEPS.get(args.suite, 300)
    camera = {"wrist": "image_1"}.get(args.camera, args.camera)
    if camera not in ("image_0", "image_1"):
        raise SystemExit(f"fpc.libero failures: --camera {args.camera!r}: expected image_0 or image_1 (wrist)")
    check_numbers(args)
    states_of = {t: suite.get_task_init_states(t) for t in tasks}
    inits_of = {t: parse_range(args.inits, len(states_of[t]), "inits") for t in tasks}
    out = pathlib.Path(args.out)
    if os.path.lexists(out) and not out.is_dir():
        raise LiberoError(f"--out {out}: exists and is not a folder")
    if (out / "fpc_failure.jsonl").exists():
        raise SystemExit(f"fpc.libero failures: {out} holds a finished output; use another --out")
    check_loop(args, ["dual-stream"], args.policy)
    keyframes = []
    oracle = LiberoOracle(record=keyframes, tolerance=args.oracle_tolerance, rule=args.oracle_rule)
    expert = ExpertPolicy(args.horizon) if args.policy == "expert" else None
    try:
        controller = fpc.Controller(expert if expert else args.policy, fpc.Supervisor.callable(oracle, camera=camera),
                                    fusion="dual-stream", history=args.history,
                                    policy_cameras=[] if expert else ["image_1"], threads=args.threads,
                                    policy_spec=args.policy_spec, **loop_settings(args))
    except (ValueError, RuntimeError, TypeError) as e:
        raise LiberoError(f"--policy {args.policy}: {first_line(e)}") from None
    writer = fpc.FailureWriter(str(out))
    progress = Progress("failures", sum(len(v) for v in inits_of.values()))
    counts = {"episodes": 0, "rollouts_succeeded": 0, "keyframes": 0, "dropped_large": 0}
    per_task = []
    for task_id in tasks:
        env, language = make_env(suite, task_id, args.render, "fast", cameras=[])
        draw_only_what_it_reads(env, controller)
        row = {"task": task_id, "language": language, "episodes": 0, "succeeded": 0, "records": 0, "no": 0}
        for init in inits_of[task_id]:
            del keyframes[:]
            ep = run_controller_episode(env, states_of[task_id][init], max_steps, controller, language,
                                        args.seed + 1000 * task_id + init, [expert, oracle], scene_seed(task_id, init))
            if len(keyframes) != len(ep["calls"]):
                raise RuntimeError(f"fpc.libero failures: task {task_id} init {init}: {len(ep['calls'])} supervisor "
                                   f"calls, {len(keyframes)} oracle answers")
            for call, k in zip(ep["calls"], keyframes):
                step = call["step"]
                answer = fpc.parse_answer(k["answer"])
                if any(m == "large" for _, m in answer.axes.values()):
                    counts["dropped_large"] += 1
                    continue
                writer.add(k["image"], language, k["event"], k["delta"], answer, episode=counts["episodes"],
                           step=step, camera="wrist" if camera == "image_1" else camera, dataset="fpc_libero",
                           file=f"{args.suite} task {task_id} init {init}")
                counts["keyframes"] += 1
                row["records"] += 1
                row["no"] += not answer.approve
            counts["episodes"] += 1
            counts["rollouts_succeeded"] += ep["success"]
            row["episodes"] += 1
            row["succeeded"] += ep["success"]
            progress.step()
        env.close()
        per_task.append(row)
    stats = {"inputs": [{"kind": "LIBERO policy rollouts", "suite": args.suite, "tasks": args.tasks,
                         "inits": args.inits, "policy": args.policy, "steered_by": "oracle", "seed": args.seed}],
             "camera": camera, "label": args.oracle_rule, "oracle_tolerance": args.oracle_tolerance, "large": "drop",
             "loop": loop_settings(args),
             **counts, "per_task": per_task}
    stats = writer.finish(stats)
    print(f"{out}: {counts['keyframes']} records from {counts['episodes']} rollouts "
          f"({counts['rollouts_succeeded']} succeeded with the oracle; {counts['dropped_large']} Large dropped); "
          f"{stats.get('answers_no', 0)} No", flush=True)
    return 0
