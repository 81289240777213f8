#!/usr/bin/env python3
"""Runs openpi's LIBERO harness (examples/libero/main.py, unchanged) on some tasks of a suite:
libero_harness.py MAIN_PY SUITE TASK_IDS [harness arguments...]. The harness evaluates every task
of its suite; here the suite's task list is cut to TASK_IDS (comma-separated) before the harness
asks LIBERO for it, so a test can run one task for a few episodes. Everything else is the
harness's own code: its env, init states, warm-up, image flips, state, step limit and success."""
import runpy
import sys

main_py, suite_name, task_ids, rest = sys.argv[1], sys.argv[2], [int(x) for x in sys.argv[3].split(",")], sys.argv[4:]

from libero.libero import benchmark  # noqa: E402

_all = benchmark.get_benchmark_dict


def _cut():
    suites = dict(_all())
    full = suites[suite_name]

    class Cut(full):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.tasks = [self.tasks[i] for i in task_ids]
            self.n_tasks = len(self.tasks)

    suites[suite_name] = Cut
    return suites


benchmark.get_benchmark_dict = _cut
sys.argv = [main_py, "--args.task-suite-name", suite_name] + rest
runpy.run_path(main_py, run_name="__main__")
