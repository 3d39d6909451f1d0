"""Scores that stand in for RL training when ranking architectures.

- :func:`one_step_scores`: the dataset's own proxy, each architecture trained one SGD step on the
  dataset and scored by the evaluator (``distillhub eval DATASET --dist SPEC``: the same numbers);
- :func:`random_dataset`: a dataset of the same shape (and inner lr) with standard-normal ``x`` and
  ``y``, whose one-step score says how much of the ranking the distilled data itself explains;
- parameter count and FLOPs (:meth:`LearnerSpec.n_params`, :meth:`LearnerSpec.flops`);
- :func:`synflow`, a data-free zero-cost proxy (Tanaka et al. 2020, as Abdelfattah et al. 2021 use it
  for NAS): with every parameter replaced by its absolute value and an all-ones input, the sum over
  weights of ``theta * dR/dtheta`` for ``R`` the sum of the outputs, in float64, through the network's
  own activations, averaged over a few initialisations.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from distillhub.dataset import Dataset
from distillhub.evaluate.core import plan_cell
from distillhub.executors.base import Executor
from distillhub.learners.distributions import get_distribution
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward
from distillhub.tasks import Task

__all__ = ["one_step_scores", "random_dataset", "synflow"]


def one_step_scores(dataset: Dataset, specs: Sequence[LearnerSpec], *, n_learners: int = 20, n_episodes: int = 10,
                    seed: int = 0, progress: bool = False, desc: str = "one-step scores",
                    executor: str | Executor | None = None, device: str = "cpu") -> list[float]:
    """The mean score of ``n_learners`` learners of each architecture, trained one step on ``dataset``,
    over ``n_episodes`` episodes each: one evaluator cell per architecture, with ``seed``, run by
    ``executor`` (default: here)."""
    from distillhub.evaluate.core import run_cells

    plans = [plan_cell(dataset, get_distribution(str(spec)), n_learners=n_learners, n_episodes=n_episodes, seed=seed,
                       device=device) for spec in specs]
    return [float(cell.scores.mean()) for cell in run_cells(plans, executor, progress=progress, desc=desc)]


def random_dataset(dataset: Dataset, *, seed: int = 0) -> Dataset:
    """``dataset``'s shape, task and inner lr with ``x`` and ``y`` drawn from a standard normal. What is not
    the instances stays the dataset's: a MuJoCo dataset's observation statistics and log-std label (without
    them its learners could not play, and only x and y would be random anyway)."""
    g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, 7]).generate_state(1)[0]))
    x = torch.randn(dataset.x.shape, generator=g)
    y = torch.randn(dataset.y.shape, generator=g)
    kept = {k: v for k, v in dataset.extras.items() if k in ("obs_mean", "obs_var", "y_logstd")}
    ds = Dataset.from_tensors(x, y, dataset.inner_lr, dataset.task, name=f"random-like-{dataset.name.split('/')[-1]}",
                              provenance={"algorithm": "random", "seed": seed, "shape_of": dataset.name},
                              description="standard-normal x and y of a distilled dataset's shape (a baseline)",
                              extras=kept)
    if "observation_normalisation" in dataset.card.meta:
        ds.card.meta["observation_normalisation"] = dataset.card.meta["observation_normalisation"]
    return ds


def synflow(spec: LearnerSpec, task: Task, *, seed: int = 0, n_inits: int = 3) -> float:
    """The synflow score of ``spec`` on ``task``'s input and output sizes (see the module docstring)."""
    total = 0.0
    for i in range(n_inits):
        g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, 3, i]).generate_state(1)[0]))
        if spec.family == "nature_cnn":
            from distillhub.learners.cnn import CNNBatch, cnn_learner_forward

            params = tuple(p.double().abs().requires_grad_() for p in CNNBatch.init([spec], task.n_actions, g).params)
            out = cnn_learner_forward(params, torch.ones(1, *task.obs_shape, dtype=torch.float64), 0, shared=True,
                                      act=spec.act)
        else:
            params = tuple(p.double().abs().requires_grad_()
                           for p in MLPStack.init([spec], task.obs_dim, task.n_actions, g).params)
            out = mlp_forward(params, torch.ones(1, 1, task.obs_dim, dtype=torch.float64), spec.act)
        grads = torch.autograd.grad(out.sum(), params)
        total += float(sum((p.detach() * q).sum() for p, q in zip(params[0::2], grads[0::2])))
    return total / n_inits
