"""The Python API for NAS and hyper-parameter scripts: load, train one step, score, tabulate."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

import pandas as pd
import torch

from distillhub.dataset import Dataset
from distillhub.envs.tasks import Task
from distillhub.errors import DistillhubError, InvalidArgumentError
from distillhub.evaluate.core import cell_seeds, scoring_task
from distillhub.evaluate.obsnorm import ObsNorm, check_obs_norm
from distillhub.evaluate.rollout import run_episodes
from distillhub.evaluate.stats import summarize
from distillhub.evaluate.tables import evaluate_arch_grid, evaluate_table
from distillhub.registry import load_dataset

__all__ = ["evaluate_df", "evaluate_grid_df", "load", "score", "train"]


def load(name_or_path: str | os.PathLike) -> Dataset:
    """A dataset by bundled name (``cartpole-2d-k3``), artifact folder, or authors' ``.pt`` file."""
    return _as_dataset(name_or_path)


def _as_dataset(dataset: Dataset | str | os.PathLike) -> Dataset:
    if isinstance(dataset, Dataset):
        return dataset
    if not isinstance(dataset, (str, os.PathLike)):
        raise InvalidArgumentError(f"expected a Dataset, a dataset name or a path, got {type(dataset).__name__}",
                                   argument="dataset")
    from distillhub.limits import check_name

    if not str(dataset).strip():  # Path("") is the current folder: never load that by accident
        raise InvalidArgumentError("the dataset name is empty; name a dataset (cartpole-2d-k3), a folder or a .pt file",
                                   argument="dataset")
    check_name(str(dataset), "dataset name")  # a part over 255 bytes is no file and no registered name
    return load_dataset(dataset)


def train(models: torch.nn.Module | Sequence[torch.nn.Module], dataset: Dataset | str, *, inplace: bool = False):
    """Train one model, or each of a list, one SGD step on ``dataset`` (copies unless ``inplace``)."""
    ds = _as_dataset(dataset)
    if isinstance(models, torch.nn.Module):
        return ds.train_module(models, inplace=inplace)
    return [ds.train_module(m, inplace=inplace) for m in models]


def score(
    models: torch.nn.Module | Sequence[torch.nn.Module],
    dataset_or_task: Dataset | Task | str,
    *,
    episodes: int = 100,
    seed: int = 0,
    names: Sequence[str] | None = None,
    device: str = "cpu",
) -> pd.DataFrame:
    """Score policies (modules mapping ``[B, *obs]`` to ``[B, n_actions]`` logits) in the task.

    Each model runs ``episodes`` episodes at once with actions sampled from softmax(logits).
    Returns one row per model: ``model, mean, std`` (across episodes), ``seconds`` and ``note``. A model
    with NaN or Inf parameters, or that outputs NaN or Inf logits at any step, cannot act: its row has
    no score (NaN) and its note says why. A model that cannot take the observations, or returns
    something other than a float tensor of ``[B, n_actions]``, is refused (``InvalidModelError``).
    """
    from distillhub.evaluate.guards import cell_bytes, finite_policy
    from distillhub.learners.modules import check_module, run_module
    from distillhub.limits import check_count, check_device, check_memory, check_seed

    episodes, seed, dev = check_count(episodes, "episodes"), check_seed(seed), check_device(device)
    task = dataset_or_task if isinstance(dataset_or_task, Task) else _as_dataset(dataset_or_task).task
    check_memory(cell_bytes(task, n_learners=1, n_episodes=episodes, k=0, specs=[]), f"score(): {episodes} episodes")
    models = [models] if isinstance(models, torch.nn.Module) else list(models)
    names = list(names) if names is not None else [f"model-{i}" for i in range(len(models))]
    if len(names) != len(models):
        raise DistillhubError(f"score(): {len(models)} models but {len(names)} names")
    rows = []
    for name, model in zip(names, models):
        what = f"score(): model `{name}`"
        check_module(model, what)
        g = torch.Generator(device=dev).manual_seed(cell_seeds(seed)[1])
        start = time.perf_counter()
        model = model.to(dev)
        broken = [n for n, p in model.named_parameters() if not bool(torch.isfinite(p).all())]
        if broken:
            rows.append({"model": name, "mean": float("nan"), "std": float("nan"), "iqm": float("nan"),
                         "episodes": episodes, "seconds": 0.0,
                         "note": f"NaN/Inf parameters ({', '.join(broken[:3])}): not scored"})
            continue

        def forward(obs: torch.Tensor, model=model, what=what) -> torch.Tensor:
            flat = obs.reshape(-1, *task.obs_shape)
            return run_module(model, flat, (flat.shape[0], task.n_actions), what).float().reshape(
                *obs.shape[:2], task.n_actions)

        policy, bad = finite_policy(forward, 1, dev)
        env = task.batched_env((1, episodes), device=dev)
        with torch.no_grad():
            returns = run_episodes(policy, env, g)[0].double().cpu().numpy()
        s = summarize(returns, seed=seed)
        note = ""
        if bool(bad.any()):
            s, note = dict.fromkeys(s, float("nan")), "NaN/Inf logits in play: it cannot act, not scored"
        rows.append({"model": name, "mean": s["mean"], "std": s["std"], "iqm": s["iqm"], "episodes": episodes,
                     "seconds": round(time.perf_counter() - start, 3), "note": note})
    return pd.DataFrame(rows)


def _checked(datasets: Sequence[Dataset], env: str | Task | None) -> list[Dataset]:
    """``datasets``, after refusing an ``env`` that is not each one's own (see ``scoring_task``)."""
    for ds in datasets:
        scoring_task(ds, env)
    return list(datasets)


def evaluate_df(datasets, distributions=("lambda",), *, n_learners: int = 100, n_episodes: int = 100, seed: int = 0,
                device: str = "cpu", env: str | Task | None = None, precision: str = "float32",
                pipeline: str | None = None, obs_norm: str | ObsNorm = "auto", max_steps: int | None = None,
                random_agent: bool = False) -> pd.DataFrame:
    """The evaluator's rows (dataset x distribution) as a DataFrame. ``env`` (``Hopper-v4``) names the
    environment to score in; it must be each dataset's own. For Atari, ``precision="bfloat16"`` and
    ``pipeline="ale-vector"`` play faster (as ``distillhub eval --precision/--pipeline``).

    ``obs_norm`` is where a MuJoCo dataset's observation statistics come from, as ``--obs-norm``:
    ``auto`` (the dataset's own), ``dataset``, ``warmup`` or ``fixed-point``, or an object with settings,
    e.g. ``FixedPoint(tol=1e-3, max_iter=12)`` (``distillhub.evaluate.obsnorm``); each row's ``note``
    says what was used (for ``fixed-point``: iterations run and the final relative change).
    ``max_steps`` truncates every episode; ``random_agent`` adds a uniform-random row per dataset.

    >>> dh.evaluate("rl2sl/hopper-k64", obs_norm="fixed-point", n_learners=20, n_episodes=5)  # doctest: +SKIP
    """
    if isinstance(datasets, (str, os.PathLike, Dataset)):
        datasets = [datasets]
    loaded = _checked([_as_dataset(d) for d in datasets], env)
    for ds in loaded:  # refuse an obs_norm a dataset cannot take before any cell runs
        check_obs_norm(obs_norm, ds)
    if isinstance(distributions, str):  # one distribution (or spec), not a sequence of one-letter names
        distributions = [distributions]
    return evaluate_table(loaded, list(distributions), n_learners=n_learners, n_episodes=n_episodes, seed=seed,
                          device=device, precision=precision, pipeline=pipeline, obs_norm=obs_norm,
                          max_steps=max_steps, random_agent=random_agent)


def evaluate_grid_df(dataset, grid: str = "L=0..5,h=32..256", *, act: str = "tanh", n_learners: int = 100,
                     n_episodes: int = 100, seed: int = 0, device: str = "cpu",
                     env: str | Task | None = None) -> pd.DataFrame:
    """One row per (L, h) architecture of ``grid``, each cell ``n_learners`` x ``n_episodes``; ``env`` as
    in :func:`evaluate_df`."""
    from distillhub.learners.spec import LearnerSpec

    (ds,) = _checked([_as_dataset(dataset)], env)
    return evaluate_arch_grid(ds, grid, base=LearnerSpec(act=act), n_learners=n_learners,
                              n_episodes=n_episodes, seed=seed, device=device)

