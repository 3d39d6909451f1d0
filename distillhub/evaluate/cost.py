"""What the evaluator costs: the seconds to initialise and train one learner one step on a dataset (the k-shot
training time that Table 3 reports beside the paper's)."""

from __future__ import annotations

import math

import torch

from distillhub.dataset import Dataset
from distillhub.learners.distributions import get_distribution

__all__ = ["kshot_seconds"]


def kshot_seconds(ds: Dataset, distribution: str, n: int = 16, repeats: int = 3, *,
                  device: str | torch.device = "cpu") -> float:
    """Seconds to initialise and train one learner one step on ``ds`` when ``n`` are trained together
    (best of ``repeats``), on ``device`` (the learners are drawn on the CPU and moved, as the evaluator
    does; a CUDA timing waits for the device to finish)."""
    import time

    dist = get_distribution(distribution)
    dev = torch.device(device)
    best = math.inf
    for r in range(repeats):
        g = torch.Generator().manual_seed(r)
        t0 = time.perf_counter()
        specs = dist.sample(n, g)
        ds.train(ds.task.impl.learner_batch(ds, specs, g, dev))
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        best = min(best, time.perf_counter() - t0)
    return round(best / n, 5)
