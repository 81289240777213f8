"""FPC-VLA in C++ under Python: dual-stream action fusion with CogACT's ensembler interface, the
supervisor's language (prompt, answers, corrections, trigger), supervisor backends, the
step-wise Controller, fpc's MuJoCo suite (fpc.sim), and the gen-data / eval commands."""
from fpc._fpc import (  # noqa: F401
    Answer,
    Controller,
    Ensembler,
    FailureWriter,
    RldsWriter,
    Supervisor,
    Trigger,
    correct,
    gen_data,
    parse_answer,
    prompt,
    render_answer,
    render_delta,
)
from fpc._fpc import eval  # noqa: F401,A004
from fpc import sim  # noqa: F401

__all__ = ["Answer", "Controller", "Ensembler", "FailureWriter", "RldsWriter", "Supervisor", "Trigger", "correct", "gen_data", "eval", "parse_answer",
           "prompt", "render_answer", "render_delta", "sim", "DualStreamEnsembler", "LatestEnsembler",
           "MeanEnsembler", "NoDecayEnsembler", "ActEnsembler", "AdaptiveEnsembler"]


def DualStreamEnsembler(pred_action_horizon, alpha=0.1, lam=0.01, beta=0.01):
    """FPC's dual-stream fusion (paper Algorithm 1) with CogACT's interface: reset() and
    ensemble_action(chunk [H, 7]) -> [7]; pred_action_horizon chunks are fused per step."""
    return Ensembler(pred_action_horizon, "dual-stream", alpha=alpha, lam=lam, beta=beta)


def LatestEnsembler(pred_action_horizon=1):
    """The ablation "use latest prediction": row 0 of the newest chunk."""
    return Ensembler(pred_action_horizon, "latest")


def MeanEnsembler(pred_action_horizon):
    """The ablation "directly average": the mean of the predictions for now."""
    return Ensembler(pred_action_horizon, "mean")


def NoDecayEnsembler(pred_action_horizon, alpha=0.1, beta=0.01):
    """The ablation "w/o time decay": dual-stream with lambda = 0."""
    return Ensembler(pred_action_horizon, "no-decay", alpha=alpha, lam=0.0, beta=beta)


def ActEnsembler(pred_action_horizon, k=0.01):
    """ACT's temporal ensembling, weights exp(-k i) with i = 0 the oldest."""
    return Ensembler(pred_action_horizon, "act", act_k=k)


def AdaptiveEnsembler(pred_action_horizon, adaptive_ensemble_alpha=0.0):
    """CogACT's AdaptiveEnsembler (sim_cogact/adaptive_ensemble.py), same arguments."""
    return Ensembler(pred_action_horizon, "adaptive", alpha=adaptive_ensemble_alpha)
