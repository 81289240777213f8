"""What python -m fpc.simpler's commands share: their --tasks, and a resumable run of episodes (a log
read back, then each record appended as its episode ends, in --jobs processes), written atomically.
"""
import json
import os

from fpc.libero.report import Progress

from .env import TASKS, SimplerError


def parse_tasks(text):
    """--tasks: all, or a comma list of the WidowX tasks."""
    tasks = list(TASKS) if text == "all" else text.split(",")
    for t in tasks:
        if t not in TASKS:
            raise SimplerError(f"--tasks: unknown task '{t}' (the WidowX tasks: {', '.join(TASKS)})")
    return tasks


def read_partial(path):
    """The records of a run's log; a line cut by a stop ends it (its episode runs again)."""
    done = []
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                try:
                    done.append(json.loads(line))
                except json.JSONDecodeError:
                    break
    return done


def write_atomic(path, text):
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def run_resumable(log, done, jobs, fn, processes, what, tag=None):
    """Rewrites `log` with the records `done` (those read back that still count), then runs fn(job)
    for each job, in `processes` spawned processes when more than one, appending each record (with
    `tag`'s entries) to the log and to `done` as it ends; progress on a terminal."""
    progress = Progress(what, len(jobs), tool="fpc.simpler")
    with open(log, "w") as f:
        for r in done:
            f.write(json.dumps(r) + "\n")
        f.flush()
        pool = None
        if processes > 1 and len(jobs) > 1:
            import multiprocessing
            pool = multiprocessing.get_context("spawn").Pool(processes)
            results = pool.imap_unordered(fn, jobs)
        else:
            results = (fn(job) for job in jobs)
        try:
            for r in results:
                r.update(tag or {})
                f.write(json.dumps(r) + "\n")
                f.flush()
                done.append(r)
                progress.step()
        finally:
            if pool is not None:
                pool.close()
                pool.join()
    return done
