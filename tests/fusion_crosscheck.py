#!/usr/bin/python3
"""Cross-checks `fpc fuse` against an independent numpy implementation of every fusion method
(paper Sec. 3.3 Algorithm 1, its ablations, ACT and CogACT ensembling) on random chunk streams.
Usage: fusion_crosscheck.py PATH_TO_FPC. Fails if any step differs by more than 1e-6."""
import json
import subprocess
import sys

import numpy as np

EPS = 1e-7


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def predictions_for_step(chunks, t, n):
    """a_t^(k) = chunk predicted at t-k, row k, for k < min(n, H, t+1); newest first."""
    horizon = chunks.shape[1]
    ks = range(min(n, horizon, t + 1))
    return np.stack([chunks[t - k, k] for k in ks])


def dual_stream(a, alpha, lam, beta):
    p, g = a[:, :6], a[:, 6]
    sim = p @ p[0] / (np.linalg.norm(p, axis=1) * np.linalg.norm(p[0]) + EPS)
    s = sigmoid(alpha * sim)
    d = np.exp(-lam * np.arange(len(a)))
    raw = np.maximum(0.0, (1.0 - beta) * s * d)
    w = raw / raw.sum()
    return np.concatenate([w @ p, [(d / d.sum()) @ g]])


def act_ensemble(a, k):
    oldest_first = a[::-1]
    w = np.exp(-k * np.arange(len(a)))
    w = w / w.sum()
    return w @ oldest_first


def adaptive(a, alpha):
    ref = a[0]
    cos = a @ ref / (np.linalg.norm(a, axis=1) * np.linalg.norm(ref) + EPS)
    w = np.exp(alpha * cos)
    return (w / w.sum()) @ a


def reference(method, a, alpha, lam, beta, act_k):
    if method == "dual-stream":
        return dual_stream(a, alpha, lam, beta)
    if method == "no-decay":
        return dual_stream(a, alpha, 0.0, beta)
    if method == "latest":
        return a[0]
    if method == "mean":
        return a.mean(axis=0)
    if method == "act":
        return act_ensemble(a, act_k)
    if method == "adaptive":
        return adaptive(a, alpha)
    raise ValueError(method)


def run_case(fpc, rng, method, steps, horizon, history, alpha, lam, beta, act_k):
    chunks = rng.normal(0.0, 0.05, size=(steps, horizon, 7))
    chunks[:, :, 6] = rng.random((steps, horizon)) > 0.5
    if rng.random() < 0.3:  # a zero-norm pose now and then
        chunks[rng.integers(steps), :, :6] = 0.0
    lines = "".join(json.dumps({"chunk": c.tolist()}) + "\n" for c in chunks)
    cmd = [fpc, "fuse", "--method", method, "--alpha", repr(alpha), "--lambda", repr(lam), "--beta", repr(beta),
           "--act-k", repr(act_k), "--history", str(history)]
    out = subprocess.run(cmd, input=lines, capture_output=True, text=True, check=True).stdout.splitlines()
    assert len(out) == steps, f"{method}: {len(out)} lines for {steps} steps"
    n = history if history > 0 else horizon
    worst = 0.0
    for t, line in enumerate(out):
        rec = json.loads(line)
        assert rec["t"] == t
        want = reference(method, predictions_for_step(chunks, t, n), alpha, lam, beta, act_k)
        worst = max(worst, float(np.max(np.abs(np.array(rec["action"]) - want))))
    return worst


def main():
    fpc = sys.argv[1]
    rng = np.random.default_rng(20261212)
    methods = ["dual-stream", "latest", "mean", "no-decay", "act", "adaptive"]
    worst_all = 0.0
    cases = 0
    for method in methods:
        for horizon, history in [(16, 0), (16, 16), (16, 4), (4, 16), (1, 0), (15, 1), (8, 3)]:
            for alpha, lam, beta, act_k in [(0.1, 0.01, 0.01, 0.01), (5.0, 0.3, 0.5, 0.2)]:
                worst = run_case(fpc, rng, method, 24, horizon, history, alpha, lam, beta, act_k)
                cases += 1
                if worst > 1e-6:
                    print(f"FAIL {method} H={horizon} N={history} alpha={alpha} lambda={lam}: max |diff| {worst:.3g}")
                    return 1
                worst_all = max(worst_all, worst)
    print(f"fusion cross-check: {cases} cases, max |fpc - numpy| = {worst_all:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
