"""The sweeps over a suite's init states: `expert` (the scripted expert alone, one process a task with
--jobs) and `eval` (fpc.Controller, every configuration on the same init states and scenes; its tasks
dealt among processes with --jobs), which resumes an unfinished run from its folder and shares or
reuses the episodes it need not run again.
"""
import json
import os
import pathlib

from .checks import LiberoError, check_numbers, make_out_dir, parse_range, read_text
from .disturb import Disturbance, parse_perturb
from .env import MAX_STEPS, load_suite, make_env, scene_seed
from .episodes import all_yes, can_share, read_episode_log, reused_episodes, shared_episode
from .experts import run_episode
from .loop import (ExpertPolicy, check_loop, draw_only_what_it_reads, load_supervisor, run_controller_episode,
                   warn_unlearned)
from .oracle import JudgedSupervisor, LiberoOracle
from .report import Progress, write_results, write_table
from .settings import CONFIGS, loop_settings, run_settings
from .shipped import resolve_shipped
from .taxonomy import FailureTaxonomy


def expert_task(suite, task_id, inits, max_steps, render=0, grasp_offset=None, step=None):
    """The expert's episodes on one task's init states: dict(task, language, episodes); step() after each."""
    env, language = make_env(suite, task_id, render)
    states = suite.get_task_init_states(task_id)
    episodes = []
    for init in inits:
        ep = run_episode(env, states[init], max_steps, grasp_offset, scene=scene_seed(task_id, init))
        ep["init"] = init
        episodes.append(ep)
        if step:
            step()
    env.close()
    return {"task": task_id, "language": language, "episodes": episodes}


def _expert_job(job):  # a worker process of `expert --jobs N`: the suite by name, loaded here
    try:
        return expert_task(load_suite(job[0]), *job[1:])
    except SystemExit as e:  # a pool's worker that exits leaves its task waiting for ever: an error instead
        raise RuntimeError(str(e)) from None


def expert_command(args):
    suite = load_suite(args.suite)
    tasks = parse_range(args.tasks, suite.n_tasks, "tasks")
    max_steps = args.max_steps or MAX_STEPS.get(args.suite, 300)
    if args.jobs < 1:
        raise SystemExit(f"fpc.libero expert: --jobs {args.jobs}: expected at least 1")
    check_numbers(args)
    jobs = [(args.suite, t, parse_range(args.inits, len(suite.get_task_init_states(t)), "inits"), max_steps,
             args.render, args.grasp_offset) for t in tasks]
    out = make_out_dir(args.out)
    result = {"suite": args.suite, "max_steps": max_steps, "render": args.render, "grasp_offset": args.grasp_offset,
              "tasks": []}
    progress = Progress("expert", sum(len(j[2]) for j in jobs))
    if args.jobs > 1 and len(jobs) > 1:
        # One task a process (its env built once). Every episode's scene is seeded from its task and
        # init state, so the results are those of one process, in the tasks' order.
        import multiprocessing
        done = {}
        with multiprocessing.get_context("spawn").Pool(min(args.jobs, len(jobs))) as pool:
            for t in pool.imap_unordered(_expert_job, jobs):
                done[t["task"]] = t
                for _ in t["episodes"]:
                    progress.step()
        result["tasks"] = [done[j[1]] for j in jobs]
    else:
        result["tasks"] = [expert_task(suite, *j[1:], step=progress.step) for j in jobs]
    tmp = out / "expert.json.tmp"
    tmp.write_text(json.dumps(result))
    os.replace(tmp, out / "expert.json")
    write_table(result, out, args.inits)
    return 0


def eval_command(args):
    # Everything is checked before anything is written in --out: the arguments, the policy and the
    # supervisor, --reuse's folders, and what the folder holds from an earlier run.
    suite = load_suite(args.suite)
    tasks = parse_range(args.tasks, suite.n_tasks, "tasks")
    configs = [c for c in args.configs.split(",") if c]
    for c in configs:
        if c not in CONFIGS:
            raise SystemExit(f"fpc.libero eval: --configs: unknown configuration {c!r} (expected {', '.join(CONFIGS)})")
    if not configs or len(set(configs)) != len(configs):
        raise LiberoError(f"--configs {args.configs!r}: expected a comma list of different configurations "
                          f"({', '.join(CONFIGS)})")
    check_numbers(args)
    parse_perturb(args.perturb)  # a clear error before anything is written
    if args.jobs < 1:
        raise LiberoError(f"--jobs {args.jobs}: expected at least 1")
    states_of = {t: suite.get_task_init_states(t) for t in tasks}
    inits_of = {t: parse_range(args.inits, len(states_of[t]), "inits") for t in tasks}
    max_steps = args.max_steps or MAX_STEPS.get(args.suite, 300)
    resolve_shipped(args, supervised=any(CONFIGS[c][1] is True for c in configs))
    check_loop(args, sorted({CONFIGS[c][0] for c in configs}), args.policy)
    import fpc
    out = pathlib.Path(args.out)
    if os.path.lexists(out) and not out.is_dir():
        raise LiberoError(f"--out {out}: exists and is not a folder")
    supervisor = None
    if args.supervisor != "none" and any(CONFIGS[c][1] is True for c in configs):
        supervisor = load_supervisor(args.supervisor)
        warn_unlearned(args.supervisor)
    # Episodes already in the folder (a finished run's episodes.jsonl, an unfinished one's
    # episodes.partial.jsonl) are kept, not rerun, when the run's settings are the same.
    settings = {"suite": args.suite, "policy": args.policy, "policy_spec": args.policy_spec, "horizon": args.horizon,
                "supervisor": args.supervisor, "history": args.history, "render": args.render,
                "render_mode": args.render_mode, "max_steps": max_steps, "oracle_tolerance": args.oracle_tolerance,
                "oracle_rule": args.oracle_rule, "scenes": "seeded per episode", **loop_settings(args),
                "perturb": args.perturb}
    run_file = out / "run.json"
    if os.path.lexists(run_file):
        before = run_settings(run_file)
        if before != settings:
            changed = sorted(k for k in set(settings) | set(before) if before.get(k) != settings.get(k))
            raise SystemExit(f"fpc.libero eval: {out} holds a run with other settings ({', '.join(changed)}); "
                             "use another --out")
    partial = out / "episodes.partial.jsonl"
    done = {}
    finished, _ = read_episode_log(out / "episodes.jsonl")
    unfinished, cut = read_episode_log(partial, cut_last_ok=True)
    for e in finished + unfinished:
        done[(e["config"], e["task"], e["init"])] = e
    reused = [e for d in args.reuse or [] for e in reused_episodes(pathlib.Path(d), settings, configs)]
    make_out_dir(out)
    if not os.path.lexists(run_file):
        tmp = out / "run.json.tmp"
        tmp.write_text(json.dumps(settings, indent=1))
        os.replace(tmp, run_file)
    if unfinished or cut is not None:  # this run's lines start on a line of their own: a line cut short goes
        text = read_text(partial)
        if cut is not None or not text.endswith("\n"):
            lines = text.splitlines(keepends=True)
            tmp = out / "episodes.partial.jsonl.tmp"
            tmp.write_text("".join(lines[:cut - 1] if cut is not None else lines + ["\n"]))
            os.replace(tmp, partial)
    if (out / "episodes.jsonl").exists():  # its episodes go on in the partial log until this run ends
        with open(partial, "a") as log:
            for e in done.values():
                log.write(json.dumps(e) + "\n")
        (out / "episodes.jsonl").unlink()
    for e in reused:
        if e["task"] in inits_of and e["init"] in inits_of[e["task"]]:
            done.setdefault((e["config"], e["task"], e["init"]), e)
    progress = Progress("eval", sum(len(v) for v in inits_of.values()) * len(configs))
    episodes = []
    with open(partial, "a") as log:
        def keep(c, task_id, init, ep, new=True):  # this run's episode: logged at once, and a twin's source
            if new:
                log.write(json.dumps(ep) + "\n")
                log.flush()
                done[(c, task_id, init)] = ep
            episodes.append(ep)
            progress.step()

        groups = [tasks[j::args.jobs] for j in range(min(args.jobs, len(tasks)))]
        if len(groups) > 1:
            _run_in_processes(args, groups, inits_of, configs, done, max_steps, keep)
        else:
            run_episodes(args, suite, tasks, inits_of, configs, done, supervisor, max_steps, keep)
    task_rows = [{"task": t, "language": suite.get_task(t).language} for t in tasks]
    episodes.sort(key=lambda e: (e["task"], e["init"], configs.index(e["config"])))
    inits_all = sorted({e["init"] for e in episodes})
    result = {"suite": args.suite, "configs": configs, "tasks": task_rows, "inits": inits_all,
              "oracle_tolerance": args.oracle_tolerance, "oracle_rule": args.oracle_rule, **loop_settings(args),
              "perturb": args.perturb,
              "inits_text": args.inits, "policy": args.policy,
              "supervisor": args.supervisor if supervisor else "none",
              "render_mode": args.render_mode, "render": args.render, "max_steps": max_steps,
              "history": args.history, "episodes": episodes}
    write_results(result, out)
    tmp = out / "episodes.jsonl.tmp"
    kept = dict(done)  # every episode of the folder, this run's configurations or not
    kept.update({(e["config"], e["task"], e["init"]): e for e in episodes})
    tmp.write_text("".join(json.dumps(e) + "\n" for e in kept.values()))
    os.replace(tmp, out / "episodes.jsonl")
    partial.unlink()
    return 0


def run_episodes(args, suite, tasks, inits_of, configs, done, supervisor, max_steps, emit):
    """eval's episodes of these tasks: init states outermost, then tasks, then configurations (a run
    stopped early has the same init states of every task, each under every configuration), one env
    per task kept open. emit(config, task, init, episode, new) for each: new False for an episode
    `done` already holds (kept from an earlier run, or reused), True for one run or shared here, which
    goes into `done` too (the twin of a later unsupervised configuration)."""
    envs, controllers = {}, {}
    states_of = {t: suite.get_task_init_states(t) for t in tasks}
    import fpc

    def keep(c, task_id, init, ep):
        done[(c, task_id, init)] = ep
        emit(c, task_id, init, ep, True)

    try:
        for position in range(max(len(v) for v in inits_of.values())):
            for task_id in tasks:
                if position >= len(inits_of[task_id]):
                    continue
                init = inits_of[task_id][position]
                # Supervised configurations first: an unsupervised one's episode is the twin of a
                # supervised one of its fusion that said Yes at every keyframe (--no-share: run it).
                for c in sorted(configs, key=lambda c: not CONFIGS[c][1]):
                    if (c, task_id, init) in done:
                        emit(c, task_id, init, done[(c, task_id, init)], False)
                        continue
                    twin = None
                    if args.share and not CONFIGS[c][1] and can_share(args.policy):
                        twin = next((s for s in configs if CONFIGS[s][1] and CONFIGS[s][0] == CONFIGS[c][0] and
                                     CONFIGS[s][2] == CONFIGS[c][2] and
                                     (s, task_id, init) in done and all_yes(done[(s, task_id, init)])), None)
                    if twin is not None:
                        keep(c, task_id, init, shared_episode(c, twin, done[(twin, task_id, init)]))
                        continue
                    if task_id not in envs:
                        envs[task_id] = make_env(suite, task_id, args.render, args.render_mode, cameras=[])
                    env, language = envs[task_id]
                    if c not in controllers:
                        fusion, supervised, disturbed = CONFIGS[c]
                        expert = ExpertPolicy(args.horizon) if args.policy == "expert" else None
                        oracle = None
                        if supervised == "oracle":
                            oracle = LiberoOracle(tolerance=args.oracle_tolerance, rule=args.oracle_rule)
                        elif supervised and supervisor is not None:  # the oracle judges its answers
                            oracle = JudgedSupervisor(supervisor, tolerance=args.oracle_tolerance,
                                                      rule=args.oracle_rule)
                        sup = (fpc.Supervisor.callable(oracle, camera=supervisor.camera if supervisor else "image_1")
                               if oracle else None)
                        controllers[c] = (fpc.Controller(expert if expert else args.policy, sup, fusion=fusion,
                                                         history=args.history,
                                                         policy_cameras=[] if expert else ["image_1"],
                                                         threads=args.threads, policy_spec=args.policy_spec,
                                                         **loop_settings(args)),
                                          [expert, oracle],
                                          # --perturb 0: +perturb runs as its base configuration
                                          Disturbance(*parse_perturb(args.perturb))
                                          if disturbed and parse_perturb(args.perturb)[1] > 0 else None)
                    controller, readers, disturbance = controllers[c]
                    draw_only_what_it_reads(env, controller)
                    ep = run_controller_episode(env, states_of[task_id][init], max_steps, controller,
                                                language, init, readers, scene_seed(task_id, init),
                                                taxonomy=FailureTaxonomy(), disturbance=disturbance)
                    ep.update({"config": c, "task": task_id, "init": init, "policy": args.policy})
                    judge = readers[1]
                    if isinstance(judge, JudgedSupervisor):
                        ep["oracle"] = list(judge.judged)
                        oracle_ms = 1000 * sum(judge.oracle_call_s)
                        ep["oracle_ms"] = oracle_ms
                        # the oracle's share of the supervisor's time is not the supervisor's: each
                        # call's own (a call a step; one mean a call if they do not match up)
                        sup_ms = ep["timing_ms"]["supervisor"]
                        asked = [i for i, v in enumerate(sup_ms) if v > 0]
                        own = [1000 * x for x in judge.oracle_call_s]
                        if len(own) != len(asked):
                            own = [oracle_ms / max(1, len(asked))] * len(asked)
                        judged_ms = dict(zip(asked, own))
                        ep["timing_ms"]["supervisor"] = [max(0.0, v - judged_ms.get(i, 0.0)) for i, v in
                                                         enumerate(sup_ms)]
                        ep["timing_ms"]["controller"] = [c_ - (v - w) for c_, v, w in
                                                         zip(ep["timing_ms"]["controller"], sup_ms,
                                                             ep["timing_ms"]["supervisor"])]
                    keep(c, task_id, init, ep)
    finally:
        for env, _ in envs.values():
            env.close()


def _eval_job(args, tasks, inits_of, configs, done, max_steps, queue):
    """A worker process of `eval --jobs N`: its tasks' episodes, each put on `queue` as it ends, then
    None; the suite, the policy and the supervisor are loaded here."""
    try:
        supervisor = None
        if args.supervisor != "none" and any(CONFIGS[c][1] is True for c in configs):
            supervisor = load_supervisor(args.supervisor)
        run_episodes(args, load_suite(args.suite), tasks, inits_of, configs, done, supervisor, max_steps,
                     lambda *item: queue.put(item))
    except SystemExit as e:  # a pool's worker that exits leaves its task waiting for ever: an error instead
        raise RuntimeError(str(e)) from None
    finally:
        queue.put(None)


def _run_in_processes(args, groups, inits_of, configs, done, max_steps, keep):
    """eval --jobs N: a process for each group of tasks, each with its own env, policy and supervisor,
    their episodes logged here as they end. Every episode's seed and scene come from its task and
    init state, so the episodes are those one process runs, in another order."""
    import multiprocessing
    ctx = multiprocessing.get_context("spawn")
    with ctx.Manager() as manager:
        queue = manager.Queue()
        with ctx.Pool(len(groups)) as pool:
            jobs = [pool.apply_async(_eval_job, (args, g, {t: inits_of[t] for t in g}, configs,
                                                 {k: v for k, v in done.items() if k[1] in g}, max_steps, queue))
                    for g in groups]
            running = len(jobs)
            while running:
                item = queue.get()
                if item is None:
                    running -= 1
                else:
                    keep(*item)
            for job in jobs:
                job.get()  # a worker's error, after every episode that ended was logged
