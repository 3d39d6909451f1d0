"""The tabular benchmark: a fidelity study's ground truth and proxies, as one artifact in the registry's format.

For N architectures x S seeds it holds each PPO run's final score, its learning curve (the training return of
every rollout, NaN where no episode ended in it), its seconds, and the environment steps at the end of each
rollout; for each architecture its spec string, parameter count and every proxy the study measured (the one-step
score, the calibrated and k-step ones, the baselines); and the task, the space, the study, the PPO settings and
the uniform random agent's return (the floor that regret is measured from).

On disk it is a folder, as a dataset is: ``nasbench.safetensors`` (the arrays; the spec list and the small
metadata as JSON in the safetensors header's metadata) beside a ``README.md`` card whose YAML front matter names
it and carries the sha256 of the tensors file, which loading checks before it reads a byte of the arrays.
Nothing is pickled, and nothing is trained when a benchmark is built: its runs come from the ground-truth cache
(:func:`~distillhub.fidelity.groundtruth.cached_runs`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from distillhub.artifact import CARD_FILE, file_problem, save_folder, sha256_file
from distillhub.errors import (
    ChecksumError,
    DatasetNotFoundError,
    DistillhubValueError,
    InvalidDatasetError,
    UnknownNameError,
)

if TYPE_CHECKING:
    from distillhub.fidelity.result import FidelityResult
    from distillhub.tasks import Task

__all__ = ["BENCHMARK_FILE", "FORMAT", "REGRET", "TabularBenchmark", "benchmark_from_result", "load_benchmark",
           "proxy_cost"]

BENCHMARK_FILE = "nasbench.safetensors"
FORMAT = "distillhub-nasbench-1"
"""The format of the tensors file; a change of what a field means is a new format, never an edit of this one."""
LICENSE = "mit"
MAX_METADATA_BYTES = 16 << 20
"""Largest JSON read from a benchmark's safetensors header: the spec list and settings, about 60 bytes an
architecture, so even a million architectures fit."""

REGRET = ("regret (%) = 100 x (best true mean return in the space - true mean return of the incumbent) / "
          "(best true mean return - the uniform random agent's return), the true mean being the mean over the "
          "benchmark's seeds; a strategy observes one seed's run of each architecture it trains (the replay draws "
          "which), so seed noise is part of every replay")
"""Regret as every replay reports it (0: the incumbent is the space's best; 100: no better than the random agent)."""

OBJECTIVES = ("return", "auc")
"""A run's result a search is judged by: the final return at the budget, or the area under the learning curve."""

_ARRAYS = ("scores", "curves", "env_steps", "seconds", "n_params", "seeds")
_PROXY_PREFIX = "proxy."

# a proxy -> the study's timings (FidelityResult.seconds keys) that make up its cost: the calibration reuses the
# one-step scores (its grid holds 1), two combinations are the one-step score re-ranked, the third re-ranks the
# small-step proxy and synflow
_PROXY_COST = {"one_step": ("one_step",), "lr_calibrated": ("one_step", "lr_calibrated"), "k_step": ("k_step",),
               "small_step": ("small_step",), "long_horizon": ("long_horizon",), "random_data": ("random_data",),
               "synflow": ("synflow",), "combo_rank": ("one_step",), "combo_binned": ("one_step",),
               "combo_zero": ("small_step", "synflow"), "n_params": (), "flops": ()}


def _bad(where: str, message: str, field_name: str | None = None) -> InvalidDatasetError:
    return InvalidDatasetError(f"{where}: {message}", field=field_name)


@dataclass
class TabularBenchmark:
    """A tabular NAS benchmark for RL: N architectures x S seeds of PPO ground truth, and per-architecture proxies.

    Arrays (numpy): ``scores`` [N, S] (each run's final score: its mean return over the study's scoring episodes),
    ``curves`` [N, S, E] (the PPO training return of each of the E rollouts, NaN where no episode ended),
    ``env_steps`` [E] (environment steps at the end of each rollout), ``seconds`` [N, S] (each run's PPO seconds),
    ``n_params`` [N], and ``proxies`` (name -> [N], higher is better)."""

    specs: list[str]
    n_params: np.ndarray
    scores: np.ndarray
    curves: np.ndarray
    env_steps: np.ndarray
    seconds: np.ndarray
    proxies: dict[str, np.ndarray]
    random_agent: float
    """The uniform random agent's mean return on the task: regret's floor."""
    task: str
    space: dict[str, Any]
    """The search space's definition (``SearchSpace.to_dict``), so that a sampler over its fields can be rebuilt."""
    study: str
    """The fidelity study whose ground truth this is (its definition's name)."""
    ppo: dict[str, Any]
    """The ground truth's PPO settings (``PPOConfig.to_dict``)."""
    seeds: list[int]
    name: str = ""
    dataset: str = ""
    """The dataset whose one-step proxies the study measured."""
    protocol: str = ""
    gt_episodes: int = 0
    study_seconds: dict[str, float] = field(default_factory=dict)
    """The study's timings (``FidelityResult.seconds``): what each proxy cost, for :func:`proxy_cost`."""
    task_spec: dict[str, Any] = field(default_factory=dict)
    """The task as a card stores it (``Task.to_dict``)."""
    path: Path | None = None
    objective: str = "return"
    """What ``scores`` holds, each run's result: its final score (``return``) or the area under its learning curve
    (``auc``, :meth:`for_objective`)."""

    def __post_init__(self) -> None:
        self.check(str(self.path / BENCHMARK_FILE) if self.path is not None else (self.name or "benchmark"))

    # ------------------------------------------------------------------ shapes
    def check(self, where: str) -> None:
        """Every array's shape against N (the specs), S (the seeds) and E (the rollouts), and finite scores."""
        n, s = len(self.specs), len(self.seeds)
        if n < 1 or s < 1:
            raise _bad(where, f"a benchmark needs at least one architecture and one seed, got {n} and {s}")
        if len(set(self.specs)) != n:
            raise _bad(where, "an architecture appears twice in the spec list", "specs")
        self.scores = np.asarray(self.scores, dtype=np.float64)
        self.curves = np.asarray(self.curves, dtype=np.float64)
        self.seconds = np.asarray(self.seconds, dtype=np.float64)
        self.env_steps = np.asarray(self.env_steps, dtype=np.int64)
        self.n_params = np.asarray(self.n_params, dtype=np.int64)
        self.proxies = {str(k): np.asarray(v, dtype=np.float64) for k, v in self.proxies.items()}
        e = self.env_steps.shape[0] if self.env_steps.ndim == 1 else -1
        want = {"scores": (n, s), "curves": (n, s, e), "env_steps": (e,), "seconds": (n, s), "n_params": (n,),
                **{f"{_PROXY_PREFIX}{k}": (n,) for k in self.proxies}}
        have = {"scores": self.scores.shape, "curves": self.curves.shape, "env_steps": self.env_steps.shape,
                "seconds": self.seconds.shape, "n_params": self.n_params.shape,
                **{f"{_PROXY_PREFIX}{k}": v.shape for k, v in self.proxies.items()}}
        for key, shape in want.items():
            if have[key] != shape or e < 1:
                raise _bad(where, f"`{key}` has shape {list(have[key])}, but {n} architectures x {s} seeds x "
                           f"{max(e, 0)} rollouts need {list(shape)}", key)
        if not np.isfinite(self.scores).all():
            raise _bad(where, "`scores` holds a non-finite value: every PPO run has a final score", "scores")
        if (np.diff(self.env_steps) <= 0).any() or self.env_steps[0] < 1:
            raise _bad(where, "`env_steps` must increase: the environment steps at the end of each rollout", "env_steps")

    @property
    def n_archs(self) -> int:
        return len(self.specs)

    @property
    def n_seeds(self) -> int:
        return len(self.seeds)

    @property
    def n_rollouts(self) -> int:
        """E: the rollouts of one full PPO run (the unit of compute is E rollouts)."""
        return int(self.env_steps.shape[0])

    @property
    def ppo_steps(self) -> int:
        """Environment steps of one full PPO run."""
        return int(self.env_steps[-1])

    # ------------------------------------------------------------------ truth and regret
    def for_objective(self, objective: str) -> TabularBenchmark:
        """This benchmark with ``objective`` as each run's result: ``return`` (itself: the final score) or ``auc``
        (the area under the run's learning curve, :func:`~distillhub.fidelity.groundtruth.curve_area`, the study's
        second target: how fast an architecture learns). Regret, the incumbent and the observed results of full
        runs then use it; successive halving still sees the training return at each rung."""
        if objective == "return":
            return self
        if objective != "auc":
            raise UnknownNameError("objective", objective, OBJECTIVES)
        from dataclasses import replace

        from distillhub.fidelity.groundtruth import curve_area

        area = np.array([[curve_area(list(c)) for c in runs] for runs in self.curves], dtype=np.float64)
        if not np.isfinite(area).all():
            raise DistillhubValueError(f"benchmark {self.name or self.study}: a run's learning curve has no ended "
                                       "episode, so it has no area; use --objective return")
        return replace(self, scores=area, objective="auc")

    def true_mean(self) -> np.ndarray:
        """Each architecture's true return: its final score's mean over the benchmark's seeds."""
        return self.scores.mean(axis=1)

    def best(self) -> int:
        """The index of the architecture with the best true return."""
        return int(np.argmax(self.true_mean()))

    def regret(self, arch: int | np.ndarray) -> np.ndarray:
        """Regret (%) of picking ``arch`` (an index or an array of them): see :data:`REGRET`."""
        truth = self.true_mean()
        best = float(truth.max())
        scale = best - self.random_agent
        if not (math.isfinite(scale) and scale > 0):
            raise DistillhubValueError(
                f"regret is measured from the random agent's return ({self.random_agent:.4g}) to the best "
                f"architecture's ({best:.4g}); in benchmark {self.name or self.study} no architecture beats the random "
                "agent, so no regret is defined: build it from a study whose PPO budget lets PPO learn")
        return 100.0 * (best - truth[np.asarray(arch)]) / scale

    def proxy(self, name: str) -> np.ndarray:
        """The scores of the proxy ``name`` (one per architecture; higher is better)."""
        if name not in self.proxies:
            raise UnknownNameError("proxy", name, self.proxies)
        return self.proxies[name]

    def filled_curves(self) -> np.ndarray:
        """``curves`` as a run observes them rollout by rollout: a rollout where no episode ended keeps the last
        training return before it (the curve is a step function of the episodes that ended), and the rollouts
        before the first ended episode read as the random agent's return (what an untrained policy gets)."""
        out = self.curves.copy()
        for e in range(out.shape[2]):
            gap = ~np.isfinite(out[:, :, e])
            out[:, :, e][gap] = out[:, :, e - 1][gap] if e else self.random_agent
        return out

    # ------------------------------------------------------------------ text
    def summary(self) -> str:
        truth = self.true_mean()
        b = self.best()
        return (f"{self.name}: {self.n_archs} architectures of `{self.space.get('name', '?')}` x {self.n_seeds} seeds of "
                f"PPO ({self.ppo_steps:,} steps, {self.n_rollouts} rollouts) on {self.task}, from study {self.study}; "
                f"best {self.specs[b]} ({truth[b]:.1f}), median {float(np.median(truth)):.1f}, random agent "
                f"{self.random_agent:.1f}; proxies: {', '.join(self.proxies) or 'none'}")

    def card_meta(self, sha256: str) -> dict[str, Any]:
        """The card's front matter."""
        truth = self.true_mean()
        return {"name": self.name, "kind": "nasbench", "format": FORMAT, "task": self.task,
                "space": self.space.get("name", ""), "n_archs": self.n_archs, "seeds": self.n_seeds,
                "ppo_steps": self.ppo_steps, "rollouts": self.n_rollouts, "study": self.study, "dataset": self.dataset,
                "random_agent": _num(self.random_agent), "best": {"spec": self.specs[self.best()],
                                                                  "mean_return": _num(float(truth.max()))},
                "proxies": list(self.proxies), "sha256": sha256, "license": LICENSE}

    def card_body(self) -> str:
        truth = self.true_mean()
        p = self.ppo
        rollout = f"{p.get('n_envs', '?')} envs x {p.get('n_steps', '?')} steps"
        return (f"# {self.name}\n\nA tabular NAS benchmark for reinforcement learning: {self.n_archs} architectures of "
                f"the `{self.space.get('name', '?')}` search space, each trained by PPO on {self.task} for "
                f"{self.ppo_steps:,} environment steps ({self.n_rollouts} rollouts of {rollout}) with {self.n_seeds} "
                f"seeds, as the fidelity study `{self.study}` trained them (protocol {self.protocol or '?'}). For every "
                "architecture and seed it holds the final score (the mean return over "
                f"{self.gt_episodes or '?'} episodes with sampled actions), the learning curve (the training return of "
                "each rollout) and the seconds PPO took; for every architecture its parameter count and the proxies "
                f"the study measured ({', '.join(self.proxies) or 'none'}) with the one-step scores of `{self.dataset}`. "
                f"True returns range from {truth.min():.1f} to {truth.max():.1f} (median {np.median(truth):.1f}); the "
                f"uniform random agent gets {self.random_agent:.1f}.\n\n"
                "Search strategies replay on it at no training cost: `distillhub nasbench replay "
                f"{self.path or 'DIR'}` reports {REGRET}.\n")

    # ------------------------------------------------------------------ io
    def save(self, path: str | os.PathLike) -> Path:
        """Write the folder (``nasbench.safetensors`` and ``README.md``) atomically; returns it."""
        from safetensors.numpy import save_file

        from distillhub.card import Card, render_card

        tensors = {"scores": self.scores, "curves": self.curves, "env_steps": self.env_steps, "seconds": self.seconds,
                   "n_params": self.n_params, "seeds": np.asarray(self.seeds, dtype=np.int64),
                   **{f"{_PROXY_PREFIX}{k}": v for k, v in self.proxies.items()}}
        folder = Path(path)
        self.path = folder

        def write(tmp: Path) -> Iterable[str]:
            save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, str(tmp / BENCHMARK_FILE),
                      metadata={"format": FORMAT, "specs": json.dumps(self.specs), "meta": json.dumps(self._meta())})
            card = Card(self.card_meta(sha256_file(tmp / BENCHMARK_FILE)), self.card_body())
            (tmp / CARD_FILE).write_text(render_card(card), encoding="utf-8")
            return [BENCHMARK_FILE, CARD_FILE]

        return save_folder(folder, write, what="benchmark")

    def _meta(self) -> dict[str, Any]:
        return {"name": self.name, "task": self.task, "task_spec": self.task_spec, "space": self.space,
                "study": self.study, "ppo": self.ppo, "random_agent": self.random_agent, "dataset": self.dataset,
                "protocol": self.protocol, "gt_episodes": self.gt_episodes, "study_seconds": self.study_seconds,
                "proxies": list(self.proxies)}

    @classmethod
    def load(cls, path: str | os.PathLike) -> TabularBenchmark:
        """Read a benchmark folder, after checking its tensors file's sha256 against the card and every array's
        declared dtype and shape; any problem is one line naming the file."""
        return load_benchmark(path)


def _num(v: float) -> float | None:
    return round(float(v), 4) if math.isfinite(v) else None


def load_benchmark(path: str | os.PathLike) -> TabularBenchmark:
    """The benchmark in the folder ``path`` (``distillhub nasbench build`` writes one): its card's sha256 checked
    against ``nasbench.safetensors`` before the arrays are read, then their dtypes and shapes."""
    from distillhub.card import parse_card, read_card_text
    from distillhub.limits import check_memory, format_bytes

    folder = Path(path)
    if not folder.is_dir():
        raise DatasetNotFoundError(f"no benchmark folder at {folder} (`distillhub nasbench build STUDY.yaml -o "
                                   f"{folder}` writes one)", name=str(folder))
    tensors_path, card_path = folder / BENCHMARK_FILE, folder / CARD_FILE
    for p in (tensors_path, card_path):
        problem = file_problem(p)
        if problem is not None:
            raise _bad(str(folder), f"not a benchmark folder: {p.name} {problem}", p.name)
    card = parse_card(read_card_text(card_path), source=str(card_path), validate=False)
    meta = card.meta
    if not isinstance(meta, dict) or meta.get("kind") != "nasbench" or not isinstance(meta.get("sha256"), str):
        raise _bad(str(card_path), "not a tabular benchmark's card (its front matter needs `kind: nasbench` and a "
                   "`sha256`)", "kind")
    size = tensors_path.stat().st_size
    check_memory(size, f"loading {tensors_path} ({format_bytes(size)})", fix="is it the right file?")
    actual = sha256_file(tensors_path)
    if actual != meta["sha256"]:
        raise ChecksumError(str(tensors_path), meta["sha256"], actual,
                            message=f"{tensors_path}: sha256 {actual} does not match the card's {meta['sha256']} "
                            "(file corrupt or modified)")
    arrays, specs, extra = _read_tensors(tensors_path)
    where = str(tensors_path)
    for key, want in (("n_archs", len(specs)), ("seeds", int(arrays["seeds"].shape[0]))):
        if meta.get(key) != want:
            raise _bad(where, f"the card says {key} = {meta.get(key)!r} but the tensors hold {want}", key)
    try:
        return TabularBenchmark(
            specs=specs, n_params=arrays["n_params"], scores=arrays["scores"], curves=arrays["curves"],
            env_steps=arrays["env_steps"], seconds=arrays["seconds"],
            proxies={k[len(_PROXY_PREFIX):]: v for k, v in arrays.items() if k.startswith(_PROXY_PREFIX)},
            random_agent=float(extra.get("random_agent", math.nan)), task=str(extra.get("task", "")),
            space=dict(extra.get("space") or {}), study=str(extra.get("study", "")), ppo=dict(extra.get("ppo") or {}),
            seeds=[int(s) for s in arrays["seeds"]], name=str(extra.get("name") or meta.get("name") or folder.name),
            dataset=str(extra.get("dataset", "")), protocol=str(extra.get("protocol", "")),
            gt_episodes=int(extra.get("gt_episodes") or 0), study_seconds=dict(extra.get("study_seconds") or {}),
            task_spec=dict(extra.get("task_spec") or {}), path=folder)
    except (TypeError, ValueError, AttributeError) as exc:
        raise _bad(where, f"its metadata is malformed ({exc.__class__.__name__}: {str(exc)[:120]})") from None


def _read_tensors(path: Path) -> tuple[dict[str, np.ndarray], list[str], dict[str, Any]]:
    """The arrays, spec list and metadata of a benchmark's safetensors file; dtypes and the format checked from
    the header before any array is read."""
    from safetensors import SafetensorError, safe_open

    from distillhub.safeload import load_json

    where = str(path)
    dtypes = {"env_steps": "I64", "n_params": "I64", "seeds": "I64"}
    try:
        with safe_open(str(path), framework="np") as f:
            header = f.metadata() or {}
            if header.get("format") != FORMAT:
                raise _bad(where, f"format {header.get('format')!r} is not {FORMAT} (not a benchmark distillhub wrote, "
                           "or one of a newer distillhub)", "format")
            keys = list(f.keys())
            missing = [k for k in _ARRAYS if k not in keys]
            unknown = [k for k in keys if k not in _ARRAYS and not k.startswith(_PROXY_PREFIX)]
            if missing or unknown:
                what = f"tensor(s) {', '.join(missing)} missing" if missing else f"unknown tensor(s) {', '.join(unknown)}"
                raise _bad(where, what, (missing or unknown)[0])
            for key in keys:
                got, want = f.get_slice(key).get_dtype(), dtypes.get(key, "F64")
                if got != want:
                    raise _bad(where, f"tensor `{key}` must be {want}, got {got}", key)

            def error(m: str) -> InvalidDatasetError:
                return _bad(where, m, "metadata")

            specs = load_json(header.get("specs", ""), where=f"{where}: metadata `specs`", max_bytes=MAX_METADATA_BYTES,
                              error=error)
            extra = load_json(header.get("meta", ""), where=f"{where}: metadata `meta`", max_bytes=MAX_METADATA_BYTES,
                              error=error)
            if not (isinstance(specs, list) and all(isinstance(s, str) for s in specs)) or not isinstance(extra, dict):
                raise _bad(where, "metadata `specs` must be a list of spec strings and `meta` a mapping", "metadata")
            arrays = {key: f.get_tensor(key) for key in keys}
    except InvalidDatasetError:
        raise
    except (SafetensorError, OSError, ValueError, RuntimeError, TypeError, OverflowError) as exc:
        detail = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise _bad(where, f"not a readable safetensors file ({detail})", BENCHMARK_FILE) from None
    return arrays, specs, extra


def proxy_cost(bench: TabularBenchmark, proxy: str) -> float | None:
    """Seconds the study spent on ``proxy`` for all of its architectures (the calibration counts the one-step
    scores it reuses; the combinations cost the one-step score; the parameter count and FLOPs are free), or None
    where the study did not record them."""
    parts = _PROXY_COST.get(proxy)
    if parts is None or any(p not in bench.study_seconds for p in parts):
        return None
    return float(sum(float(bench.study_seconds[p]) for p in parts))


def benchmark_from_result(result: FidelityResult, *, task: Task | None = None, study: str | None = None,
                          name: str | None = None) -> TabularBenchmark:
    """The tabular benchmark of a fidelity study: its proxies from ``result.archs`` and its runs (score, learning
    curve, seconds) from the ground-truth cache, read only (nothing is trained: a missing entry is
    :class:`~distillhub.errors.GroundTruthNotCachedError` naming ``study``, the run that writes it). ``task``
    defaults to the task of ``result.dataset`` (loaded from the registry); ``name`` to ``nasbench-<study>``."""
    from distillhub.fidelity.groundtruth import cached_runs
    from distillhub.fidelity.settings import NOT_PROXIES, PROXIES

    settings, archs = result.settings, result.archs
    if task is None:
        from distillhub.registry import load_dataset

        task = load_dataset(result.dataset).task
    if task.name != result.task:
        raise DistillhubValueError(f"the study ran on {result.task}, not on {task.name}")
    label = study or f"{result.dataset} on `{result.space.name}`"
    where = f"the ground truth of study {label}"
    specs = [str(s) for s in archs["spec"]]
    seeds = list(range(settings.seeds))
    runs = cached_runs(task, specs, seeds=seeds, env_steps=settings.ppo_steps, config=result.ppo,
                       episodes=settings.gt_episodes, device=settings.device, study=study)
    rollouts = result.ppo.epochs_for(settings.ppo_steps)
    n, s = len(specs), len(seeds)
    scores, seconds = np.zeros((n, s)), np.zeros((n, s))
    curves = np.full((n, s, rollouts), np.nan)
    for i, spec in enumerate(specs):
        for j, seed in enumerate(seeds):
            entry = runs[(spec, seed)]
            curve = entry.get("train_returns") or []
            if len(curve) != rollouts:
                raise _bad(where, f"the cached run of {spec} seed {seed} holds {len(curve)} rollouts of training "
                           f"return, not {rollouts}: run the study again without the cache for it", "train_returns")
            curves[i, j] = [math.nan if v is None else float(v) for v in curve]
            scores[i, j], seconds[i, j] = float(entry["score"]), float(entry["seconds"])
    for j, seed in enumerate(seeds):
        col = f"gt_seed{seed}"
        if col in archs.columns and not np.allclose(archs[col].to_numpy(dtype=np.float64), scores[:, j], rtol=1e-9,
                                                    atol=1e-9, equal_nan=True):
            raise _bad(where, f"the cached scores of seed {seed} differ from the study's saved `{col}`: its results were "
                       "written by another run; run the study again", col)
    proxies = {k: archs[k].to_numpy(dtype=np.float64) for k in PROXIES if k in archs.columns and k not in NOT_PROXIES}
    env_steps = np.arange(1, rollouts + 1, dtype=np.int64) * result.ppo.rollout_steps
    return TabularBenchmark(
        specs=specs, n_params=archs["n_params"].to_numpy(dtype=np.int64), scores=scores, curves=curves,
        env_steps=env_steps, seconds=seconds, proxies=proxies, random_agent=float(result.random_agent), task=task.name,
        space=result.space.to_dict(), study=label, ppo=result.ppo.to_dict(), seeds=seeds,
        name=name or f"nasbench-{Path(study).stem if study else result.dataset.replace('/', '-')}", dataset=result.dataset, protocol=result.protocol,
        gt_episodes=settings.gt_episodes, study_seconds={k: float(v) for k, v in result.seconds.items()},
        task_spec=task.to_dict())
