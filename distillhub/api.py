"""The Python API for NAS and hyper-parameter scripts: load, train one step, score, tabulate.

It imports torch and pandas when first called, not when imported (``import distillhub`` stays quick).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from distillhub.errors import DistillhubError, InvalidArgumentError
from distillhub.evaluate.options import EvalOptions

if TYPE_CHECKING:
    import pandas as pd
    import torch

    from distillhub.dataset import Dataset
    from distillhub.tasks import Task

__all__ = ["EvalOptions", "evaluate_df", "evaluate_grid_df", "load", "score", "train"]


def load(name_or_path: str | os.PathLike) -> Dataset:
    """A dataset by bundled name (``cartpole-2d-k3``), artifact folder, or authors' ``.pt`` file."""
    return _as_dataset(name_or_path)


def _as_dataset(dataset: Dataset | str | os.PathLike) -> Dataset:
    from distillhub.dataset import Dataset
    from distillhub.registry import load_dataset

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
    import torch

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
    import pandas as pd
    import torch

    from distillhub.evaluate.core import cell_seeds
    from distillhub.evaluate.guards import cell_bytes, finite_policy
    from distillhub.evaluate.rollout import run_episodes
    from distillhub.evaluate.stats import summarize
    from distillhub.learners.modules import check_module, run_module
    from distillhub.limits import check_count, check_device, check_memory, check_seed
    from distillhub.tasks import Task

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


def evaluate_df(datasets, distributions=("lambda",), *, options: EvalOptions | None = None,
                executor: Any = None, **settings: Any) -> pd.DataFrame:
    """The evaluator's rows (dataset x distribution) as a DataFrame, for a dataset (a :class:`Dataset`, a
    name or a path) or a list of them, and one distribution (name or spec) or a list.

    ``options`` (an :class:`~distillhub.evaluate.options.EvalOptions`) and ``settings`` (any of its fields
    by name, which replace the options') say how: ``n_learners`` x ``n_episodes`` per cell (default 100 x
    100), ``seed``, ``device``, ``max_envs``, ``max_steps`` (truncate every episode), ``obs_norm`` and
    ``warmup_steps`` (where a MuJoCo dataset's observation statistics come from, as ``--obs-norm``: ``auto``,
    the dataset's own, or ``warmup``, ``fixed-point``, or an object such as ``FixedPoint(tol=1e-3)``; each
    row's ``note`` says what was used), ``env`` (``Hopper-v4``: the environment to score in, which must be
    each dataset's own), ``precision`` and ``pipeline`` (Atari: ``"bfloat16"`` and ``"ale-vector"`` play
    faster, as ``--precision/--pipeline``) and ``random_agent`` (a uniform-random row per dataset).
    ``executor`` runs the cells' chunks: ``"local"`` (the default, here), ``"ray"`` or an
    :class:`~distillhub.executors.Executor`; the rows are the same on any.

    >>> dh.evaluate("rl2sl/hopper-k64", obs_norm="warmup", n_learners=20, n_episodes=5)  # doctest: +SKIP
    >>> dh.evaluate("cartpole-2d-k3", max_envs=2500, executor="ray")  # doctest: +SKIP
    """
    from distillhub.dataset import Dataset
    from distillhub.evaluate.tables import evaluate_table

    opts = EvalOptions.of(options, **settings)
    if isinstance(datasets, (str, os.PathLike, Dataset)):
        datasets = [datasets]
    if isinstance(distributions, str):  # one distribution (or spec), not a sequence of one-letter names
        distributions = [distributions]
    return evaluate_table([_as_dataset(d) for d in datasets], list(distributions), opts, executor=executor)


def evaluate_grid_df(dataset, grid: str = "L=0..5,h=32..256", *, act: str = "tanh", paper_rows: bool = False,
                     options: EvalOptions | None = None, executor: Any = None, **settings: Any) -> pd.DataFrame:
    """One row per (L, h) architecture of ``grid`` (``act`` between layers; ``paper_rows``: rows as the
    paper's Table 5 labels them), each cell evaluated with ``options`` and ``settings`` as in
    :func:`evaluate_df` (``random_agent`` adds its row, with no ``L`` or ``h``), run by ``executor``."""
    from distillhub.evaluate.tables import evaluate_arch_grid
    from distillhub.learners.spec import LearnerSpec

    opts = EvalOptions.of(options, **settings)
    return evaluate_arch_grid(_as_dataset(dataset), grid, opts, base=LearnerSpec(act=act), paper_rows=paper_rows,
                              executor=executor)
