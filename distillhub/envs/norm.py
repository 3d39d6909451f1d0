"""Observation normalisation by a running mean and variance, as gymnasium's ``NormalizeObservation``: what
MuJoCo training runs update and what a MuJoCo dataset ships frozen (``obs_mean``/``obs_var``)."""

from __future__ import annotations

import torch

__all__ = ["CLIP", "EPS", "RunningNorm"]

CLIP = 10.0
EPS = 1e-8


class RunningNorm:
    """Running mean/variance (parallel Welford), initialised like gymnasium's RunningMeanStd."""

    def __init__(self, dim: int, mean: torch.Tensor | None = None, var: torch.Tensor | None = None, *,
                 frozen: bool = False) -> None:
        self.mean = torch.zeros(dim, dtype=torch.float64) if mean is None else mean.double().clone()
        self.var = torch.ones(dim, dtype=torch.float64) if var is None else var.double().clone()
        self.count = 1e-4
        self.frozen = frozen

    def update(self, x: torch.Tensor) -> None:
        if self.frozen:
            return
        x = x.double().reshape(-1, self.mean.numel())
        b_mean, b_var, b = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta = b_mean - self.mean
        tot = self.count + b
        self.mean = self.mean + delta * b / tot
        m2 = self.var * self.count + b_var * b + delta.pow(2) * self.count * b / tot
        self.var = m2 / tot
        self.count = tot

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        self.update(x)
        return ((x.double() - self.mean) / torch.sqrt(self.var + EPS)).clamp(-CLIP, CLIP).float()
