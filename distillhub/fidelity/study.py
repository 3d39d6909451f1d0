"""A fidelity study: does a dataset's one-step score rank architectures the way RL training does?

Sample ``n_archs`` architectures from a search space (or only those within a parameter budget,
:mod:`.budget`); score each by the dataset's one-step proxy, by the proxies meant to survive the scale of
the space (inner-lr calibration, k-step training, longer episodes, two free combinations: :mod:`.proxies`)
and by the baselines (parameter count, FLOPs, synflow, a random dataset of the same shape); train each by
PPO on the real environment for ``ppo_steps`` steps with ``seeds`` seeds (cached, see :mod:`.groundtruth`);
and report how well every proxy ranks the architectures against that ground truth (:mod:`.metrics`), for
both of a NAS user's targets (the return at the budget and the area under the learning curve), beside the
ground truth's own noise ceiling, spread and share above the random agent. A ground truth whose noise
ceiling is below ``min_ceiling`` (0.8) says so and headlines no correlation.

``distillhub fidelity DATASET``, ``distillhub table eval/fidelity.yaml`` and :func:`distillhub.fidelity`
all call :func:`run_fidelity`; :func:`fidelity_card_block` turns a result into a dataset card's
``fidelity`` block.
"""

from __future__ import annotations

import os
import time
from dataclasses import fields, replace
from typing import Any

import numpy as np
import pandas as pd

from distillhub.dataset import Dataset
from distillhub.errors import InvalidSpecError
from distillhub.executors import Executor, get_executor
from distillhub.fidelity.budget import sample_within
from distillhub.fidelity.groundtruth import ground_truth, protocol_of
from distillhub.fidelity.metrics import (
    METRICS,
    bootstrap_metrics,
    noise_ceiling,
    param_bins,
    rank_metrics,
)
from distillhub.fidelity.ppo import PPOConfig, check_trainable, effective_config
from distillhub.fidelity.proxies import (
    binned_ranks,
    calibrated_scores,
    horizon_scores,
    k_step_scores,
    one_step_scores,
    random_dataset,
    rank_average,
    synflow,
    with_inner_lr,
)
from distillhub.fidelity.result import (
    FidelityResult,
    fidelity_card_block,
    finite_values,
    format_card_block,
    groups_markdown,
)
from distillhub.fidelity.settings import NOT_PROXIES, PROXIES, TARGETS, FidelitySettings, settings_from_mapping
from distillhub.learners.space import load_space

__all__ = ["PROXIES", "TARGETS", "FidelityResult", "FidelitySettings", "fidelity_card_block", "format_card_block",
           "groups_markdown", "run_fidelity", "settings_from_mapping"]

# proxy column of the architecture table -> its label in the metrics table (the k-step and horizon labels
# carry their settings: FidelityResult.label)

def _dataset(ref: Dataset | str | os.PathLike) -> Dataset:
    if isinstance(ref, Dataset):
        return ref
    from distillhub.registry import load_dataset

    return load_dataset(ref)


def run_fidelity(dataset: Dataset | str | os.PathLike, settings: FidelitySettings | None = None, *,
                 ppo: PPOConfig | None = None, progress: bool = False, executor: str | Executor | None = None,
                 **overrides: Any) -> FidelityResult:
    """Run a fidelity study of ``dataset`` (a :class:`Dataset`, name or folder); ``overrides`` replace
    fields of ``settings`` (e.g. ``n_archs=20, seeds=2``). Everything is seeded: the same settings give the
    same tables (the ground truth, cached or not, bit for bit). ``executor`` (``local``, ``ray``) runs the
    ground truth's chunks and the one-step cells; by default the ground truth runs in ``settings.jobs``
    local processes and the cells here."""
    from distillhub.errors import DistillhubTypeError, did_you_mean

    if settings is not None and not isinstance(settings, FidelitySettings):
        raise DistillhubTypeError(f"settings must be a FidelitySettings, got {type(settings).__name__}",
                                  argument="settings")
    if ppo is not None and not isinstance(ppo, PPOConfig):
        raise DistillhubTypeError(f"ppo must be a PPOConfig, got {type(ppo).__name__}", argument="ppo")
    if not isinstance(dataset, (Dataset, str, os.PathLike)):
        raise DistillhubTypeError(f"dataset must be a Dataset, a dataset name or a path, got {type(dataset).__name__}",
                                  argument="dataset")
    names = [f.name for f in fields(FidelitySettings)]
    for key in overrides:
        if key not in names:
            raise DistillhubTypeError(f"unknown fidelity setting `{key}`{did_you_mean(key, names)}; the settings are "
                                      f"FidelitySettings' fields: {', '.join(names)}", argument=key)
    settings = replace(settings or FidelitySettings(), **overrides)
    ppo = ppo or PPOConfig()
    if executor is not None:
        executor = get_executor(executor)  # one Ray connection for the ground truth and the cells
    from distillhub.limits import check_device

    check_device(settings.device)  # `cuda` without CUDA: one line, before anything runs
    space = load_space(settings.space) if settings.space else None  # a bad space fails before any dataset loads
    ds = _dataset(dataset)
    task = ds.task
    check_trainable(task)
    ppo = effective_config(task, ppo)  # MuJoCo/gym: the family's own PPO defaults where none was given
    arch = task.impl.learner_arch
    if space is None:
        space = load_space("nature-cnn" if arch == "nature_cnn" else "mlp")
        settings = replace(settings, space=space.name)
    if space.family != arch:
        raise InvalidSpecError(f"search space `{space.name}` holds {space.family} learners; {ds.name} is a "
                               f"{task.family} task whose learners are {arch}: use a {arch} space such as "
                               f"`{'nature-cnn' if arch == 'nature_cnn' else 'mlp'}`")
    if settings.param_budget is not None:  # a parameter-matched space: the in-budget architectures of the stream
        specs, draws = sample_within(space, settings.n_archs, settings.space_seed, settings.param_budget, task)
    else:
        specs, draws = space.sample(settings.n_archs, settings.space_seed), None
    seconds: dict[str, float] = {}

    t0 = time.perf_counter()
    gt = ground_truth(task, specs, seeds=settings.seeds, env_steps=settings.ppo_steps, config=ppo,
                      episodes=settings.gt_episodes, jobs=settings.jobs, chunk=settings.chunk, progress=progress,
                      executor=executor, device=settings.device)
    seconds["ground_truth"] = time.perf_counter() - t0
    order = [str(s) for s in specs]
    per_seed = gt.pivot(index="spec", columns="seed", values="score").loc[order]
    per_seed_auc = gt.pivot(index="spec", columns="seed", values="auc").loc[order]

    t0 = time.perf_counter()
    from distillhub.evaluate.core import evaluate_random

    # the floor of the ground truth: as many episodes as scored one policy, from 4 agents
    random_agent = float(evaluate_random(task, n_agents=4, n_episodes=settings.gt_episodes, seed=settings.seed,
                                         device=settings.device).scores.mean())
    seconds["random_agent"] = time.perf_counter() - t0

    cells: dict[str, Any] = {"n_learners": settings.learners, "n_episodes": settings.episodes, "seed": settings.seed,
             "progress": progress, "executor": executor, "device": settings.device}
    t0 = time.perf_counter()
    one = one_step_scores(ds, specs, desc=f"one-step scores ({ds.name})", **cells)
    seconds["one_step"] = time.perf_counter() - t0
    extra: dict[str, Any] = {}
    if settings.lr_grid:
        t0 = time.perf_counter()
        extra["lr_calibrated"], extra["lr_best"], _ = calibrated_scores(ds, specs, settings.lr_grid, one_step=one, **cells)
        seconds["lr_calibrated"] = time.perf_counter() - t0
    if settings.small_step:
        t0 = time.perf_counter()
        extra["small_step"] = one_step_scores(with_inner_lr(ds, settings.small_step), specs,
                                              desc=f"one-step scores, inner lr x{settings.small_step:g}", **cells)
        seconds["small_step"] = time.perf_counter() - t0
    if settings.k_steps:
        t0 = time.perf_counter()
        extra["k_step"] = k_step_scores(ds, specs, settings.k_steps, **cells)
        seconds["k_step"] = time.perf_counter() - t0
    if settings.horizon and task.max_return is not None:  # only a capped return saturates
        t0 = time.perf_counter()
        extra["long_horizon"] = horizon_scores(ds, specs, settings.horizon, **cells)
        seconds["long_horizon"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rnd = one_step_scores(random_dataset(ds, seed=settings.seed), specs, desc="one-step scores (random dataset)", **cells)
    seconds["random_data"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    syn = [synflow(s, task, seed=settings.seed) for s in specs]
    seconds["synflow"] = time.perf_counter() - t0

    n_params = np.array([s.n_params(task.obs_dim, task.n_actions) for s in specs], dtype=np.int64)
    bins = param_bins(n_params, settings.bins)
    archs = pd.DataFrame({
        # a CNN of the nature_cnn space has alpha_a's fixed shape: no depth or width to group by
        "spec": order, "L": [s.L if s.family == "mlp" else np.nan for s in specs],
        "h": [s.h if s.L and s.family == "mlp" else np.nan for s in specs],
        "act": [s.act if s.L else "" for s in specs], "init": [s.init for s in specs],
        "out_gain": [s.output_gain for s in specs],
        "n_params": n_params, "size_bin": bins,
        "flops": [s.flops(task.obs_dim, task.n_actions) for s in specs],
        "synflow": syn, "one_step": one, **extra,
        "combo_rank": rank_average(one, n_params), "combo_binned": binned_ranks(one, bins), "random_data": rnd,
        "gt_mean": per_seed.mean(axis=1).to_numpy(), "gt_std": per_seed.std(axis=1, ddof=0).to_numpy(),
        "gt_auc_mean": per_seed_auc.mean(axis=1).to_numpy(), "gt_auc_std": per_seed_auc.std(axis=1, ddof=0).to_numpy(),
    })
    if "small_step" in extra:  # two cheap scores that err differently (the matched study: 0.43 and 0.29 alone)
        archs.insert(archs.columns.get_loc("combo_binned") + 1, "combo_zero", rank_average(extra["small_step"], syn))
    for seed in per_seed.columns:
        archs[f"gt_seed{seed}"] = per_seed[seed].to_numpy()
    for seed in per_seed_auc.columns:
        archs[f"gt_auc_seed{seed}"] = per_seed_auc[seed].to_numpy()

    rows = []
    keys = [k for k in PROXIES if k in archs.columns or k in NOT_PROXIES]
    for target, seeds_table in (("return", per_seed), ("auc", per_seed_auc)):
        truth = archs["gt_mean" if target == "return" else "gt_auc_mean"].to_numpy(dtype=np.float64)
        for key in keys:
            if key == "noise_ceiling":
                fn = noise_ceiling(seeds_table.to_numpy(dtype=np.float64), size=n_params, bins=bins)
            else:
                fn = _paired(finite_values(archs[key].to_numpy(dtype=np.float64)), truth, n_params, bins)
            stats = bootstrap_metrics(fn, len(archs), n_resamples=settings.bootstrap, seed=settings.seed)
            first = target == "return"
            for i, metric in enumerate(METRICS):
                v, lo, hi = stats[metric]
                rows.append({"dataset": ds.name, "proxy": PROXIES[key], "key": key, "target": target, "metric": metric,
                             "value": v, "ci_low": lo, "ci_high": hi, "n_archs": len(archs),
                             "n_learners": settings.learners, "n_episodes": settings.episodes, "seed": settings.seed,
                             "seconds": seconds.get("ground_truth" if key == "noise_ceiling" else key, 0.0)
                             if i == 0 and first else 0.0})
    result = FidelityResult(ds.name, task.name, settings, ppo, space, pd.DataFrame(rows), archs, seconds,
                            protocol_of(task), random_agent, draws)
    labels = {k: result.label(k) for k in keys}
    result.metrics["proxy"] = result.metrics["key"].map(labels)
    return result


def _paired(proxy: np.ndarray, truth: np.ndarray, size: np.ndarray | None = None, bins: np.ndarray | None = None):
    """The metrics of ``proxy`` against ``truth`` on the architectures ``index`` (size-controlled ones with
    ``size``, the parameter counts, in ``bins``)."""
    if size is None:
        return lambda index: rank_metrics(proxy[index], truth[index])
    return lambda index: rank_metrics(proxy[index], truth[index], size=size[index],
                                      bins=None if bins is None else bins[index])
