"""The Python API for NAS and hyper-parameter scripts: load, train one step, score, tabulate.

Every function checks its arguments before it does anything and raises distillhub's own errors, each also the
built-in a caller would catch (:class:`~distillhub.errors.InvalidArgumentTypeError` is a ``TypeError`` and a
``ValueError``; :class:`~distillhub.errors.InvalidArgumentError` a ``ValueError``), never a bare ``TypeError``
or ``AttributeError`` from deep inside. It imports torch and pandas when first called, not when imported
(``import distillhub`` stays quick).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from distillhub.errors import InvalidArgumentError, InvalidArgumentTypeError, strip_control
from distillhub.evaluate.options import EvalOptions

if TYPE_CHECKING:
    import pandas as pd
    import torch

    from distillhub.dataset import Dataset
    from distillhub.tasks import Task

__all__ = ["EvalOptions", "evaluate_df", "evaluate_grid_df", "import_legacy", "load", "score", "train"]


def load(name_or_path: str | os.PathLike) -> Dataset:
    """A dataset by bundled name (``cartpole-2d-k3``), artifact folder, or authors' ``.pt`` file."""
    return _as_dataset(name_or_path)


def _as_dataset(dataset: Dataset | str | os.PathLike) -> Dataset:
    from distillhub.dataset import Dataset
    from distillhub.registry import load_dataset

    if isinstance(dataset, Dataset):
        return dataset
    if not isinstance(dataset, (str, os.PathLike)):
        raise InvalidArgumentTypeError(f"expected a Dataset, a dataset name or a path, got {type(dataset).__name__}",
                                       argument="dataset")
    from distillhub.limits import check_name

    if not str(dataset).strip():  # Path("") is the current folder: never load that by accident
        raise InvalidArgumentError("the dataset name is empty; name a dataset (cartpole-2d-k3), a folder or a .pt file",
                                   argument="dataset")
    check_name(str(dataset), "dataset name")  # a part over 255 bytes is no file and no registered name
    return load_dataset(dataset)


def _modules(models: Any, what: str) -> list:
    """``models`` (one ``torch.nn.Module`` or an iterable of them) as a list; its elements are checked by the
    caller (``InvalidModelError`` names the one that is no module)."""
    import torch

    if isinstance(models, torch.nn.Module):
        return [models]
    if isinstance(models, (str, bytes, Mapping)) or not isinstance(models, Iterable):
        raise InvalidArgumentTypeError(f"{what}: models must be a torch.nn.Module or a list of them, got "
                                       f"{type(models).__name__}", argument="models")
    return list(models)


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidArgumentTypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}",
                                       argument=name)
    return value


def train(models: torch.nn.Module | Sequence[torch.nn.Module], dataset: Dataset | str, *, inplace: bool = False):
    """Train one model, or each of a list, one SGD step on ``dataset`` (copies unless ``inplace``)."""
    import torch

    _flag(inplace, "inplace")
    batch = _modules(models, "train()")
    ds = _as_dataset(dataset)
    if isinstance(models, torch.nn.Module):
        return ds.train_module(models, inplace=inplace)
    return [ds.train_module(m, inplace=inplace) for m in batch]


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
    if episodes > 2**63 - 1:
        raise InvalidArgumentError(f"episodes must be at most 2**63 - 1, got {episodes}", argument="episodes")
    task = dataset_or_task if isinstance(dataset_or_task, Task) else _as_dataset(dataset_or_task).task
    check_memory(cell_bytes(task, n_learners=1, n_episodes=episodes, k=0, specs=[]), f"score(): {episodes} episodes")
    models = _modules(models, "score()")
    if names is not None and (isinstance(names, (str, bytes)) or not isinstance(names, Iterable)):
        raise InvalidArgumentTypeError(f"score(): names must be a list of strings, got {type(names).__name__}",
                                       argument="names")
    names = list(names) if names is not None else [f"model-{i}" for i in range(len(models))]
    if any(not isinstance(n, str) for n in names):
        raise InvalidArgumentTypeError("score(): names must be strings, got "
                                       f"{', '.join(sorted({type(n).__name__ for n in names if not isinstance(n, str)}))}",
                                       argument="names")
    names = [strip_control(n) for n in names]  # a name is printed and stored in the table's rows
    if len(names) != len(models):
        raise InvalidArgumentError(f"score(): {len(models)} models but {len(names)} names", argument="names")
    for name, model in zip(names, models):
        check_module(model, f"score(): model `{name}`")  # every model checked before the first plays
    _warm_up(task, episodes, dev)
    rows = []
    for name, model in zip(names, models):
        what = f"score(): model `{name}`"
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


def _warm_up(task: Task, episodes: int, device) -> None:
    """Pay the one-time costs of playing ``task`` (imports, the first environment and its emulator or simulator,
    torch's first kernels) before any model's clock starts, so ``seconds`` is each model's own and the first
    model is not charged for the start-up: one short episode of all-zero logits, untimed and discarded."""
    import torch

    from distillhub.evaluate.rollout import run_episodes

    env = task.batched_env((1, min(episodes, 2)), device=device, max_steps=2)
    try:
        with torch.no_grad():
            run_episodes(lambda obs: torch.zeros(*obs.shape[:2], task.n_actions, device=obs.device), env,
                         torch.Generator(device=device).manual_seed(0))
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()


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
    from distillhub.learners.distributions import Distribution

    opts = EvalOptions.of(options, **settings)
    if isinstance(datasets, (str, os.PathLike, Dataset)):
        datasets = [datasets]
    if isinstance(datasets, Mapping) or not isinstance(datasets, Iterable):
        raise InvalidArgumentTypeError(f"datasets must be a Dataset, a name, a path or a list of them, got "
                                       f"{type(datasets).__name__}", argument="datasets")
    if isinstance(distributions, (str, Distribution)):  # one distribution (or spec), not a sequence of letters
        distributions = [distributions]
    if isinstance(distributions, Mapping) or not isinstance(distributions, Iterable):
        raise InvalidArgumentTypeError(f"distributions must be a name, a spec or a list of them, got "
                                       f"{type(distributions).__name__}", argument="distributions")
    distributions = list(distributions)
    bad = sorted({type(d).__name__ for d in distributions if not isinstance(d, (str, Distribution))})
    if bad:
        raise InvalidArgumentTypeError(f"distributions must be names (lambda), specs (mlp(L=2,h=64)) or "
                                       f"Distributions, got {', '.join(bad)}", argument="distributions")
    _check_executor(executor)
    return evaluate_table([_as_dataset(d) for d in datasets], distributions, opts, executor=executor)


def _check_executor(executor: Any) -> None:
    from distillhub.executors import Executor

    if executor is not None and not isinstance(executor, (str, Executor)):
        raise InvalidArgumentTypeError(f"executor must be `local`, `ray` or an Executor, got {type(executor).__name__}",
                                       argument="executor")


def evaluate_grid_df(dataset, grid: str = "L=0..5,h=32..256", *, act: str = "tanh", paper_rows: bool = False,
                     options: EvalOptions | None = None, executor: Any = None, **settings: Any) -> pd.DataFrame:
    """One row per (L, h) architecture of ``grid`` (``act`` between layers; ``paper_rows``: rows as the
    paper's Table 5 labels them), each cell evaluated with ``options`` and ``settings`` as in
    :func:`evaluate_df` (``random_agent`` adds its row, with no ``L`` or ``h``), run by ``executor``."""
    from distillhub.evaluate.tables import evaluate_arch_grid
    from distillhub.learners.spec import LearnerSpec

    opts = EvalOptions.of(options, **settings)
    if not isinstance(grid, (str, dict)):
        raise InvalidArgumentTypeError(f"grid must be a string such as `L=0..5,h=32..256` or a mapping "
                                       f"{{'L': [...], 'h': [...]}}, got {type(grid).__name__}", argument="grid")
    if not isinstance(act, str):
        raise InvalidArgumentTypeError(f"act must be an activation name (tanh, relu, linear), got "
                                       f"{type(act).__name__}", argument="act")
    _flag(paper_rows, "paper_rows")
    _check_executor(executor)
    return evaluate_arch_grid(_as_dataset(dataset), grid, opts, base=LearnerSpec(act=act), paper_rows=paper_rows,
                              executor=executor)


def import_legacy(path: str | os.PathLike, *, task: Any = None, k: int | None = None, name: str | None = None,
                  source_url: str | None = None, encoder: str | os.PathLike | None = None,
                  encoder_url: str | None = None) -> Dataset:
    """Convert an authors' file into a :class:`~distillhub.dataset.Dataset` (not yet saved):
    :func:`distillhub.registry.legacy.import_legacy`, its arguments checked first (a path, a task or its name, a
    positive ``k``, names and URLs of text without control characters)."""
    from distillhub.limits import check_count, check_name
    from distillhub.registry.legacy import import_legacy as convert
    from distillhub.tasks import Task

    for arg, value in (("path", path), ("encoder", encoder)):
        if value is None and arg == "encoder":
            continue
        if not isinstance(value, (str, os.PathLike)):
            raise InvalidArgumentTypeError(f"import_legacy(): {arg} must be a path, got {type(value).__name__}",
                                           argument=arg)
        if not str(value).strip():
            raise InvalidArgumentError(f"import_legacy(): {arg} is empty; name the authors' file", argument=arg)
        check_name(str(value), arg)
    if task is not None and not isinstance(task, (str, Task)):
        raise InvalidArgumentTypeError(f"import_legacy(): task must be a Task or a task name (cartpole-2d), got "
                                       f"{type(task).__name__}", argument="task")
    if k is not None:
        k = check_count(k, "k")
    for arg, value in (("name", name), ("source_url", source_url), ("encoder_url", encoder_url)):
        if value is None:
            continue
        if not isinstance(value, str):
            raise InvalidArgumentTypeError(f"import_legacy(): {arg} must be a string, got {type(value).__name__}",
                                           argument=arg)
        if strip_control(value) != value or not value.strip():
            raise InvalidArgumentError(f"import_legacy(): {arg} must be a non-empty string without control "
                                       "characters", argument=arg)
    if name is not None:
        check_name(name, "name")
    return convert(path, task=task, k=k, name=name, source_url=source_url, encoder=encoder, encoder_url=encoder_url)
