#!/usr/bin/env python3
"""What one answer at a close does to a LIBERO episode: the embedded policy under fpc.Controller,
with a scripted supervisor (fpc.Supervisor.callable) that answers every open Yes and every close
as the variant says:

  yes            Yes (the loop as without a supervisor)
  bare-no        a bare "No." at the first close, then Yes (only the hold's delay)
  oracle-close   the LIBERO oracle's answer (libero.LiberoOracle, --oracle-tolerance, --oracle-rule)

Prints, per init state and variant, success, steps, and each answer with the goal object's bottom
height (m; still where it started at an open: the grasp missed) and the oracle's delta (m) at that
moment. The third slice of docs/libero-notes.md used it on libero_spatial task 2, init states 22
and 24 (--lift, --correction-steps, --oracle-rule outcome: the fourth slice's):

  MUJOCO_GL=egl PYTHONPATH=build/python .venv/bin/python bench/libero_close_answers.py \\
      --policy out/libero_replica/libero_spatial/policy_s0 --task 2 --inits 22,24 --small-step 0.05
"""
import argparse

import fpc
from fpc import libero as L

VARIANTS = ("yes", "bare-no", "oracle-close")


def episode(suite, task, init, args, variant):
    env, language = L.make_env(suite, task, args.render, "fast", cameras=[])
    oracle = L.LiberoOracle(tolerance=args.oracle_tolerance, rule=args.oracle_rule)
    log, closes = [], [0]

    def answer(image, instruction, event):
        lo, _ = L.extent(env, oracle.goal[0])
        said = oracle(image, instruction, event)
        if event != "close" or variant == "yes":
            text = "Yes."
        elif variant == "bare-no":
            text = "No." if closes[0] == 0 else "Yes."
        else:
            text = said
        closes[0] += event == "close"
        d = L.oracle_delta(env, oracle.goal, event, oracle.grasp_offset, oracle.place_height)
        log.append(f"{event}: {text} (object bottom {lo[2]:.3f}, oracle delta {d[0]:+.3f} {d[1]:+.3f} {d[2]:+.3f})")
        return text

    answer.start = oracle.start  # run_controller_episode starts what reads the sim
    controller = fpc.Controller(args.policy, fpc.Supervisor.callable(answer, camera="image_1"),
                                correction_mode=args.correction_mode, small_step=args.small_step,
                                settle_steps=args.settle_steps, correction_steps=args.correction_steps,
                                lift=args.lift,
                                policy_cameras=["image_1"])
    L.draw_only_what_it_reads(env, controller)
    ep = L.run_controller_episode(env, suite.get_task_init_states(task)[init], L.MAX_STEPS.get(args.suite, 300),
                                  controller, language, init, [None, answer], L.scene_seed(task, init))
    env.close()
    return ep, log


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--suite", default="libero_spatial")
    p.add_argument("--policy", required=True, help="an embedded policy directory")
    p.add_argument("--task", type=int, default=2)
    p.add_argument("--inits", default="22,24")
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--correction-mode", default="hold", choices=["hold", "paper", "still"])
    p.add_argument("--small-step", type=float, default=0.01)
    p.add_argument("--settle-steps", type=int, default=0)
    p.add_argument("--correction-steps", type=int, default=1)
    p.add_argument("--lift", type=float, default=0.0, help="at a close, m up and down a step (0: off)")
    p.add_argument("--oracle-tolerance", type=float, default=0.01)
    p.add_argument("--oracle-rule", choices=L.ORACLE_RULES, default="pose")
    p.add_argument("--render", type=int, default=128)
    args = p.parse_args()
    suite = L.load_suite(args.suite)
    for init in [int(v) for v in args.inits.split(",")]:
        for variant in args.variants.split(","):
            if variant not in VARIANTS:
                raise SystemExit(f"--variants: unknown {variant!r} (expected {', '.join(VARIANTS)})")
            ep, log = episode(suite, args.task, init, args, variant)
            print(f"task {args.task} init {init} {variant}: success {ep['success']}, {ep['steps']} steps", flush=True)
            for line in log:
                print("   ", line, flush=True)


if __name__ == "__main__":
    main()
