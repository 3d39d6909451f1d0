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

Proxies meant to survive the scale of a search space (issue 32), each one or more evaluator cells per
architecture, so each costs what ``distillhub eval`` costs for those cells:

- :func:`calibrated_scores`: the best one-step score over a grid of inner-lr multipliers (:data:`LR_GRID`), the
  dataset's inner lr times each. One learned lr suits the architectures the dataset was distilled for; the
  size of the step an architecture takes depends on its fan-in, activation and output gain. A grid of five
  costs five cells per architecture (four beside the plain one-step score's);
- :func:`k_step_scores`: ``k`` plain SGD steps on the dataset with its own lr (:class:`KStepDataset`), then scored;
- :func:`horizon_scores`: the one-step score with episodes capped at ``horizon`` steps instead of the
  environment's own limit. On N-D cart-pole the cap is 500 and good learners all reach it, so the top of a
  ranking is a tie; a cap of 2,000 (``max_steps``, which replaces cart-pole's limit) tells them apart. Only
  for tasks with a return cap (``Task.max_return``);
- :func:`rank_average` and :func:`binned_ranks`: free combinations of scores already computed.

:func:`evaluate_calibrated` is the calibration for users: ``distillhub eval --calibrate-lr`` and its API.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import pandas as pd
import torch
from scipy import stats as sstats

from distillhub.dataset import Dataset
from distillhub.errors import InvalidSettingsError
from distillhub.evaluate.core import CellPlan, CellResult, evaluate_random, plan_cell, play_task, run_cells
from distillhub.evaluate.options import EvalOptions
from distillhub.executors.base import Executor, Job
from distillhub.learners.distributions import Distribution, get_distribution
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward
from distillhub.tasks import Task

__all__ = ["LR_GRID", "MAX_K_STEPS", "KStepDataset", "binned_ranks", "calibrated_scores", "cell_means",
           "evaluate_calibrated", "horizon_scores", "k_step_dataset", "k_step_scores", "one_step_scores",
           "parse_lr_grid", "random_dataset", "rank_average", "synflow", "with_inner_lr"]

LR_GRID = (1 / 16, 1 / 4, 1.0, 4.0, 16.0)
"""The default inner-lr multipliers of :func:`calibrated_scores`: two octaves of four either side of the dataset's lr."""
MAX_K_STEPS = 10
"""Most SGD steps :func:`k_step_scores` takes (k = 2..10: beyond that it is training, not a proxy)."""


def parse_lr_grid(value: Any, *, flag: str = "--lr-grid") -> tuple[float, ...]:
    """A grid of inner-lr multipliers: ``"1/16,1/4,1,4,16"`` (fractions or decimals), a list of numbers,
    ``"default"`` (:data:`LR_GRID`) or ``"off"``/``[]`` (no calibration: the empty grid). Each multiplier must be
    a finite number > 0, and each may appear once; anything else is refused in one line."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "off"):
        return ()
    if isinstance(value, str) and value.strip().lower() == "default":
        return LR_GRID
    if isinstance(value, str):
        if not value.strip():
            raise InvalidSettingsError(f"{flag} is empty; give multipliers such as 1/16,1/4,1,4,16 (or off for none)")
        items: list[Any] = [v.strip() for v in value.split(",")]
        if any(not v for v in items):
            raise InvalidSettingsError(f"{flag} {value!r} has an empty multiplier; give positive numbers such as "
                                       "1/16,1/4,1,4,16 (or off)")
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise InvalidSettingsError(f"{flag} must be a comma-separated list of multipliers (1/16,1/4,1,4,16), got "
                                   f"{type(value).__name__}")
    grid = []
    for v in items:
        m = _number(v)
        if m is None:
            raise InvalidSettingsError(f"{flag}: {v!r} is not a number; give positive multipliers such as 1/16,1/4,1,4,16")
        if not math.isfinite(m) or m <= 0:
            raise InvalidSettingsError(f"{flag}: every inner-lr multiplier must be a finite number > 0, got {v!r} "
                                       "(a multiplier of 0 takes no step; the grid is e.g. 1/16,1/4,1,4,16)")
        grid.append(m)
    if len(set(grid)) != len(grid):
        raise InvalidSettingsError(f"{flag}: a multiplier is listed twice in {', '.join(f'{m:g}' for m in grid)}")
    return tuple(grid)


def _number(v: Any) -> float | None:
    """``v`` as a float (``"1/16"``, ``"0.25"``, ``4``, ``"nan"``), or None if it is no number."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    if isinstance(v, str):
        text = v.strip().replace("_", "")
        try:
            return float(text)
        except ValueError:
            pass
        try:
            return float(Fraction(text))
        except (ValueError, ZeroDivisionError):
            return None
    return None


def with_inner_lr(dataset: Dataset, multiplier: float) -> Dataset:
    """``dataset`` with its inner lr times ``multiplier`` (the same tensors and card otherwise; itself for 1)."""
    if multiplier == 1.0:
        return dataset
    return dataclasses.replace(dataset, inner_lr=dataset.inner_lr * float(multiplier))


@dataclass
class KStepDataset(Dataset):
    """A dataset that trains learners ``steps`` plain SGD steps (each on all of ``x`` and ``y``, its own inner
    lr) instead of one. The evaluator calls :meth:`train`, so every cell of it is the evaluator's own cell;
    built by :func:`k_step_dataset` (which also takes the log-std label of continuous control there)."""

    steps: int = 1

    def train(self, learners):
        dev = learners.device
        x, y, lr = self.x.to(dev), self.y.to(dev), self.inner_lr.to(dev)
        for _ in range(self.steps):
            learners = learners.trained(x, y, lr)
        return learners


def k_step_dataset(dataset: Dataset, steps: int) -> Dataset:
    """``dataset`` training ``steps`` SGD steps (:class:`KStepDataset`; itself for one step). Continuous control:
    the evaluator takes one closed-form step of the shared log-std (from 0 towards ``y_logstd``, rate ``a = 2 lr /
    A``); ``k`` steps reach ``y (1 - (1 - a)^k)``, which one step reaches from the label ``y (1 - (1 - a)^k) / a``,
    so that label stands in for it here: the log-std trains ``k`` steps too, exactly."""
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_K_STEPS:
        raise InvalidSettingsError(f"k-step training takes 2 to {MAX_K_STEPS} SGD steps, got {steps!r}")
    if steps == 1:
        return dataset
    extras = dict(dataset.extras)
    if "y_logstd" in extras:
        y = extras["y_logstd"]
        a = 2.0 * float(dataset.inner_lr) / y.numel()
        extras["y_logstd"] = y * ((1 - (1 - a) ** steps) / a) if a != 0 else y * steps
    base = {f.name: getattr(dataset, f.name) for f in dataclasses.fields(Dataset)}
    return KStepDataset(**{**base, "extras": extras}, steps=steps)


def cell_means(datasets: Sequence[Dataset], specs: Sequence[LearnerSpec], *, n_learners: int = 20, n_episodes: int = 10,
               seed: int = 0, max_steps: int | None = None, progress: bool = False, desc: str = "proxy scores",
               executor: str | Executor | None = None, device: str = "cpu") -> np.ndarray:
    """``[len(datasets), len(specs)]``: each architecture's mean score (over ``n_learners`` learners x
    ``n_episodes`` episodes) trained on each dataset, one evaluator cell each with ``seed`` (so every dataset's
    cell of an architecture has the same initial learners and episode draws), all run by ``executor`` at once.
    A cell with a learner left without a finite score (diverged) has no mean (NaN)."""
    plans = [plan_cell(ds, get_distribution(str(spec)), n_learners=n_learners, n_episodes=n_episodes, seed=seed,
                       device=device, max_steps=max_steps) for ds in datasets for spec in specs]
    cells = run_cells(plans, executor, progress=progress, desc=desc)
    return np.array([float(cell.scores.mean()) for cell in cells], dtype=np.float64).reshape(len(datasets), len(specs))


def one_step_scores(dataset: Dataset, specs: Sequence[LearnerSpec], *, n_learners: int = 20, n_episodes: int = 10,
                    seed: int = 0, progress: bool = False, desc: str = "one-step scores",
                    executor: str | Executor | None = None, device: str = "cpu",
                    max_steps: int | None = None) -> list[float]:
    """The mean score of ``n_learners`` learners of each architecture, trained one step on ``dataset``,
    over ``n_episodes`` episodes each: one evaluator cell per architecture, with ``seed``, run by
    ``executor`` (default: here); ``max_steps`` caps the episodes (None: the environment's own limit)."""
    return cell_means([dataset], specs, n_learners=n_learners, n_episodes=n_episodes, seed=seed, max_steps=max_steps,
                      progress=progress, desc=desc, executor=executor, device=device)[0].tolist()


def _nearest_one_first(grid: Sequence[float]) -> list[int]:
    """The grid's indices, the multiplier nearest 1 (in octaves) first: among equal scores the least change wins."""
    return sorted(range(len(grid)), key=lambda i: (abs(math.log(grid[i])), grid[i]))


def _best(scores: np.ndarray, grid: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``scores`` ``[len(grid), n]``: the best finite value and its multiplier (NaN where none; among
    equal scores the multiplier nearest 1)."""
    order = _nearest_one_first(grid)
    finite = np.isfinite(scores[order])
    filled = np.where(finite, scores[order], -np.inf)
    idx = filled.argmax(axis=0)  # the first in that order among equals
    any_ok = finite.any(axis=0)
    best = np.where(any_ok, filled[idx, np.arange(scores.shape[1])], np.nan)
    return best, np.where(any_ok, np.asarray(grid, dtype=np.float64)[order][idx], np.nan)


def calibrated_scores(dataset: Dataset, specs: Sequence[LearnerSpec], grid: Sequence[float] = LR_GRID, *,
                      one_step: Sequence[float] | None = None, **cells: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-architecture inner-lr calibration: each architecture's one-step score with the dataset's inner lr times
    each multiplier of ``grid`` (the same learners and episodes for every multiplier), and the best of them.
    Returns ``(best, best_multiplier, per_multiplier [len(grid), n])``; a multiplier at which a learner diverged is
    not a candidate, and an architecture without any finite score gets NaN. ``one_step`` (the scores at
    multiplier 1, if computed already with the same cell settings) saves that cell. ``cells``: as
    :func:`cell_means` takes them."""
    grid = parse_lr_grid(list(grid))
    if not grid:
        raise InvalidSettingsError("the inner-lr grid is empty: give multipliers such as 1/16,1/4,1,4,16")
    todo = [m for m in grid if not (m == 1.0 and one_step is not None)]
    got = cell_means([with_inner_lr(dataset, m) for m in todo], specs, **{"desc": "inner-lr calibration", **cells})
    rows = {m: got[i] for i, m in enumerate(todo)}
    if one_step is not None and 1.0 in grid:
        rows[1.0] = np.asarray(one_step, dtype=np.float64)
    per = np.stack([rows[m] for m in grid])
    best, mult = _best(per, grid)
    return best, mult, per


def k_step_scores(dataset: Dataset, specs: Sequence[LearnerSpec], steps: int = 5, **cells: Any) -> np.ndarray:
    """Each architecture's score after ``steps`` SGD steps on ``dataset`` with its inner lr (:func:`k_step_dataset`)."""
    if isinstance(steps, int) and steps == 1:
        raise InvalidSettingsError("k-step training takes 2 to 10 steps; one step is the one-step score")
    return cell_means([k_step_dataset(dataset, steps)], specs, **{"desc": f"{steps}-step scores", **cells})[0]


def horizon_scores(dataset: Dataset, specs: Sequence[LearnerSpec], horizon: int = 2000, **cells: Any) -> np.ndarray:
    """Each architecture's one-step score with episodes capped at ``horizon`` steps (see the module docstring)."""
    return cell_means([dataset], specs, max_steps=horizon, **{"desc": f"one-step scores, {horizon}-step episodes", **cells})[0]


def _ranks(values) -> np.ndarray:
    """Average ranks (1 = lowest), a NaN (no finite score) ranked below every number."""
    v = np.asarray(values, dtype=np.float64)
    return sstats.rankdata(np.where(np.isfinite(v), v, -np.inf))


def rank_average(*scores) -> np.ndarray:
    """The mean of each architecture's ranks by ``scores`` (e.g. the one-step score and the parameter count): a
    combination that needs no new evaluation."""
    return np.mean([_ranks(s) for s in scores], axis=0)


def binned_ranks(score, labels) -> np.ndarray:
    """``score`` ranked within each bin of ``labels`` (parameter-count bins), the bins in order: bin ``b``'s
    architectures get ``b + (their percentile rank by score within the bin)``, so the bins order the ranking and
    the score orders each bin."""
    score, labels = np.asarray(score, dtype=np.float64), np.asarray(labels)
    out = np.empty(len(score), dtype=np.float64)
    for b in np.unique(labels):
        idx = labels == b
        out[idx] = b + _ranks(score[idx]) / (idx.sum() + 1)
    return out


def evaluate_calibrated(datasets: Sequence[Dataset], distributions: Sequence[str | Distribution],
                        options: EvalOptions | None = None, *, grid: Sequence[float] | str = LR_GRID,
                        progress: bool = False, executor: str | Executor | None = None, **settings: Any) -> pd.DataFrame:
    """The evaluator's rows (as :func:`distillhub.evaluate.tables.evaluate_table` gives them) with the inner lr
    calibrated per architecture: every cell is evaluated with the dataset's inner lr times each multiplier of
    ``grid`` (the same learners and episodes each time), and each architecture's learners keep the multiplier
    whose mean score is best (per learner in a ``space:`` distribution, where each learner is an architecture of
    its own; for the whole cell where all share one). Costs ``len(grid)`` evaluations (5x for the default grid);
    the row's ``note`` names the multipliers chosen. ``options`` and ``settings`` as ``evaluate_table`` takes them."""
    grid = parse_lr_grid(grid, flag="--calibrate-lr")
    if not grid:
        raise InvalidSettingsError("--calibrate-lr: the grid is empty; give multipliers such as 1/16,1/4,1,4,16")
    opts = EvalOptions.of(options, **settings)
    dists = [get_distribution(d) if isinstance(d, str) else d for d in distributions]
    plans: list[CellPlan | Job] = []
    layout = []
    for ds in datasets:
        opts.check(ds)
        for dist in dists:
            layout.append(("cell", len(plans)))
            plans += [plan_cell(with_inner_lr(ds, m), dist, **opts.cell_kwargs()) for m in grid]
        if opts.random_agent:
            layout.append(("random", len(plans)))
            plans.append(Job(evaluate_random, (play_task(ds, opts.pipeline),),
                             {**opts.random_kwargs(), "dataset_name": ds.name}, label=f"{ds.name} / random agent"))
    results = run_cells(plans, executor, progress=progress, desc="evaluating (inner lr calibrated)")
    rows = []
    for kind, start in layout:
        if kind == "random":
            rows.append(results[start].row())
            continue
        rows.append(_calibrated_cell(results[start : start + len(grid)], grid).row())
    return pd.DataFrame(rows)


def _calibrated_cell(cells: Sequence[CellResult], grid: Sequence[float]) -> CellResult:
    """One cell from its evaluations at each multiplier: per architecture (spec), the scores at the multiplier
    whose mean over that architecture's learners is best (a multiplier where one diverged is no candidate; none
    left: the plain one's, whose statistics leave the diverged out)."""
    first = cells[0]
    scores = np.stack([c.scores for c in cells])  # [grid, learners]
    specs = first.specs
    chosen = np.empty(len(specs), dtype=np.float64)
    out = np.empty(len(specs), dtype=np.float64)
    cut = np.stack([c.truncated if c.truncated is not None else np.zeros(len(specs), np.int64) for c in cells])
    truncated = np.zeros(len(specs), dtype=np.int64)  # each learner's episodes that max_steps cut, at its multiplier
    order = _nearest_one_first(grid)  # among equal means the multiplier nearest 1; none finite: that one's scores
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for spec in dict.fromkeys(specs):
            idx = np.array([s == spec for s in specs])
            means = scores[order][:, idx].mean(axis=1)
            best = order[int(np.where(np.isfinite(means), means, -np.inf).argmax())]
            out[idx], chosen[idx], truncated[idx] = scores[best, idx], grid[best], cut[best, idx]
    counts = {m: int((chosen == m).sum()) for m in grid}
    picked = ", ".join(f"x{_fmt(m)}: {n}" for m, n in counts.items() if n)
    note = (f"inner lr calibrated per architecture over x{', x'.join(_fmt(m) for m in grid)} of the dataset's "
            f"({len(grid)} evaluations; learners at each: {picked})")
    return CellResult(first.dataset, f"{first.distribution} (lr calibrated)", first.n_learners, first.n_episodes,
                      first.seed, out, sum(c.seconds for c in cells), first.device, list(specs),
                      "; ".join(n for n in (first.note, note) if n), truncated, first.max_steps)


def _fmt(m: float) -> str:
    """``1/16``, ``4``, ``0.3``: a multiplier as a user writes it."""
    f = Fraction(m).limit_denominator(64)
    return str(f) if float(f) == m else f"{m:g}"


def random_dataset(dataset: Dataset, *, seed: int = 0) -> Dataset:
    """``dataset``'s shape, task and inner lr with ``x`` and ``y`` drawn from a standard normal. What is not
    the instances stays the dataset's: a MuJoCo dataset's observation statistics and log-std label (without
    them its learners could not play, and only x and y would be random anyway)."""
    g = torch.Generator().manual_seed(int(np.random.SeedSequence([seed, 7]).generate_state(1)[0]))
    x = torch.randn(dataset.x.shape, generator=g)
    y = torch.randn(dataset.y.shape, generator=g)
    kept = {k: v for k, v in dataset.extras.items() if k in ("obs_mean", "obs_var", "y_logstd")}
    ds = Dataset.from_tensors(x, y, dataset.inner_lr, dataset.task, name=f"random-like-{dataset.name.split('/')[-1]}",
                              provenance={"kind": "random", "algorithm": "random", "seed": seed, "shape_of": dataset.name},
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
