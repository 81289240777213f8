#!/usr/bin/python3
"""Per-call cost of ensemble_action from Python: fpc's ensemblers against CogACT's numpy
AdaptiveEnsembler (../shared/peers/cogact/sim_cogact/adaptive_ensemble.py), called as SimplerEnv
calls it ([16, 7] chunks). Usage: PYTHONPATH=build/python bench/python_ensemble.py [fpc|cogact CALLS]
With no arguments: a table of microseconds per call (best of 5 timeit repeats). With
`fpc N` or `cogact N`: N calls in this process and nothing else, for whole-process timing."""
import importlib.util
import os
import sys
import timeit

import numpy as np

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
PEERS = os.environ.get("FPC_PEERS") or os.path.join(SRC, "..", "shared", "peers")


def cogact(horizon, alpha):
    path = os.path.join(PEERS, "cogact", "sim_cogact", "adaptive_ensemble.py")
    spec = importlib.util.spec_from_file_location("adaptive_ensemble", path)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m.AdaptiveEnsembler(horizon, alpha)


chunks = [np.random.default_rng(k).normal(size=(16, 7)) for k in range(64)]
if len(sys.argv) == 3:
    import fpc
    e = fpc.AdaptiveEnsembler(7, 0.1) if sys.argv[1] == "fpc" else cogact(7, 0.1)
    for i in range(int(sys.argv[2])):
        e.ensemble_action(chunks[i % 64])
    sys.exit(0)

import fpc  # noqa: E402

rows = [("CogACT AdaptiveEnsembler (numpy), 7 chunks", cogact(7, 0.1)),
        ("fpc.AdaptiveEnsembler, 7 chunks", fpc.AdaptiveEnsembler(7, 0.1)),
        ("fpc.DualStreamEnsembler, 7 chunks", fpc.DualStreamEnsembler(7)),
        ("CogACT AdaptiveEnsembler (numpy), 2 chunks", cogact(2, 0.1)),
        ("fpc.AdaptiveEnsembler, 2 chunks", fpc.AdaptiveEnsembler(2, 0.1)),
        ("fpc.DualStreamEnsembler, 4 chunks (fpc's default N)", fpc.DualStreamEnsembler(4))]
for name, e in rows:
    i = [0]

    def call():
        e.ensemble_action(chunks[i[0] & 63])
        i[0] += 1

    n = 20000
    best = min(timeit.repeat(call, number=n, repeat=5)) / n
    print(f"| {name} | {best * 1e6:.2f} µs |")
