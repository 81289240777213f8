#!/usr/bin/python3
"""Exports a TorchScript policy obeying fpc's contract (docs/torchscript.md):
forward(image: Tensor[1,3,H,W] float in [0,1], instruction: str) -> Tensor[K,7].
This one is analytic, so the test knows its output: row k = [mean(image), k * 0.01, -0.02,
0, 0, 0.05, 1 if "close" in instruction else 0]. Usage: export_torchscript.py OUT.pt [K]"""
import sys

import torch


class AnalyticPolicy(torch.nn.Module):
    def __init__(self, horizon: int):
        super().__init__()
        self.horizon = horizon

    def forward(self, image: torch.Tensor, instruction: str) -> torch.Tensor:
        out = torch.zeros(self.horizon, 7)
        out[:, 0] = image.mean()
        out[:, 1] = torch.arange(self.horizon, dtype=torch.float32) * 0.01
        out[:, 2] = -0.02
        out[:, 5] = 0.05
        if "close" in instruction:
            out[:, 6] = 1.0
        return out


if __name__ == "__main__":
    horizon = int(sys.argv[2]) if len(sys.argv) > 2 else 16
    torch.jit.script(AnalyticPolicy(horizon)).save(sys.argv[1])
