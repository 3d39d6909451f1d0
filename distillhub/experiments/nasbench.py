"""A fidelity study's saved result read back, and the tabular NAS benchmark built from it.

``distillhub table eval/fidelity_gt.yaml`` writes ``eval/results/fidelity_gt.{md,csv,json}``, ``-archs.csv`` (every
architecture's proxies and ground truth) and ``-settings.json`` (the settings as run, the ground truth's quality and
the study's seconds). :func:`read_fidelity_result` turns those files and the definition back into a
:class:`~distillhub.fidelity.result.FidelityResult` (nothing is evaluated or trained), and :func:`build_benchmark`
adds each run's learning curve from the ground-truth cache
(:func:`~distillhub.fidelity.nasbench.table.benchmark_from_result`).
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from distillhub.errors import GroundTruthNotCachedError, InvalidSpecError
from distillhub.experiments.definition import Experiment, dataset_ref, load_experiment
from distillhub.fidelity.nasbench.table import TabularBenchmark, benchmark_from_result
from distillhub.fidelity.result import FidelityResult
from distillhub.safeload import read_json, read_text

if TYPE_CHECKING:
    from distillhub.tasks import Task

__all__ = ["build_benchmark", "read_fidelity_result"]

MAX_RESULT_BYTES = 64 << 20
"""Largest saved study file read: an architecture's row of ``-archs.csv`` is about 600 bytes."""

# what must agree between a definition and the settings its saved results were run with: the architectures and
# their ground truth (the one-step cells' sizes may differ, e.g. `--agents` on the command line)
_SAME = ("space", "n_archs", "space_seed", "param_budget", "ppo_steps", "seeds", "gt_episodes", "device")


def _where(exp: Experiment, results_dir: Path) -> str:
    return f"`distillhub table {exp.path}`" + (f" --results-dir {results_dir}" if results_dir != exp.results_dir else "")


def read_fidelity_result(exp: Experiment, results_dir: str | os.PathLike | None = None) -> FidelityResult:
    """The result of the fidelity definition ``exp`` as ``distillhub table`` saved it in ``results_dir`` (default:
    ``results/`` beside the definition): the architectures table, the metrics, the seconds and the random agent's
    return (recomputed, as the study computed it, where an older run saved no ``-settings.json``). Results written
    by a run of another version of the definition (other architectures, budget or seeds) are refused."""
    return _read(exp, results_dir)[0]


def _read(exp: Experiment, results_dir: str | os.PathLike | None) -> tuple[FidelityResult, Task]:
    import pandas as pd

    from distillhub.fidelity.groundtruth import protocol_of
    from distillhub.fidelity.ppo import effective_config
    from distillhub.fidelity.study import settings_from_mapping
    from distillhub.learners.space import load_space

    if exp.kind != "fidelity":
        raise InvalidSpecError(f"{exp.path} is a `{exp.kind}` definition; a benchmark is built from a `fidelity` one "
                               "(such as eval/fidelity_gt.yaml)")
    if len(exp.datasets) != 1:
        raise InvalidSpecError(f"{exp.path}: a fidelity study names exactly one dataset under `datasets`")
    out = Path(results_dir) if results_dir is not None else exp.results_dir
    settings, ppo = settings_from_mapping(exp.fidelity, where=str(exp.path))
    archs_path = out / f"{exp.name}-archs.csv"
    if not archs_path.exists():
        raise GroundTruthNotCachedError(f"{archs_path} is missing: the study has not been run (or not saved there); "
                                        f"run {_where(exp, out)} first", study=str(exp.path))

    def bad(message: str) -> InvalidSpecError:
        return InvalidSpecError(message)

    text = read_text(archs_path, kind="study's architecture table", max_bytes=MAX_RESULT_BYTES, error=bad)
    try:
        archs = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InvalidSpecError(f"{archs_path} is not a study's architecture table ({exc.__class__.__name__})") from None
    if "spec" not in archs.columns or "n_params" not in archs.columns:
        raise InvalidSpecError(f"{archs_path} has no `spec` and `n_params` columns: not a fidelity study's -archs.csv")
    saved_path = out / f"{exp.name}-settings.json"
    saved: dict[str, Any] = {}
    if saved_path.exists():
        found = read_json(saved_path, kind="study's settings", max_bytes=MAX_RESULT_BYTES, error=bad)
        saved = found if isinstance(found, dict) else {}
    ran = saved.get("settings") or {}
    mine = asdict(settings)
    for key in _SAME:
        if key in ran and ran[key] != mine[key] and not (key == "space" and not mine[key]):
            raise InvalidSpecError(f"{out / exp.name}.*: written by a run with {key} = {ran[key]!r}, but {exp.path} now "
                                   f"says {mine[key]!r}: run {_where(exp, out)} again")
    seed_cols = [c for c in archs.columns if c.startswith("gt_seed")]
    if len(archs) != settings.n_archs or len(seed_cols) != settings.seeds:
        raise InvalidSpecError(f"{archs_path} holds {len(archs)} architectures x {len(seed_cols)} seeds, but {exp.path} "
                               f"asks for {settings.n_archs} x {settings.seeds}: run {_where(exp, out)} again")
    ds = dataset_ref(exp, exp.datasets[0])
    task = ds.task
    ppo = effective_config(task, ppo)
    if ran.get("ppo") not in (None, ppo.to_dict()):
        raise InvalidSpecError(f"{out / exp.name}.*: written by a run with other PPO settings than {exp.path}'s: run "
                               f"{_where(exp, out)} again")
    arch = task.impl.learner_arch
    space = load_space(ran.get("space_definition") or settings.space or ("nature-cnn" if arch == "nature_cnn" else "mlp"))
    metrics = pd.DataFrame()
    metrics_path = out / f"{exp.name}.json"
    if metrics_path.exists():
        rows = read_json(metrics_path, kind="study's metrics", max_bytes=MAX_RESULT_BYTES, error=bad)
        metrics = pd.DataFrame(rows if isinstance(rows, list) else [])
    seconds = {str(k): float(v) for k, v in (saved.get("seconds") or {}).items()}
    if not seconds and {"key", "seconds"} <= set(metrics.columns):  # older runs: each proxy's first row holds its seconds
        for key, value in metrics.groupby("key", sort=False)["seconds"].max().items():
            seconds["ground_truth" if key == "noise_ceiling" else str(key)] = float(value)
    truth = (saved.get("ground_truth") or [{}])[0]
    random_agent = truth.get("random agent") if isinstance(truth, dict) else None
    if not isinstance(random_agent, (int, float)) or not math.isfinite(random_agent):
        from distillhub.evaluate.core import evaluate_random

        # as run_fidelity computes it: as many episodes as scored one policy, from 4 agents
        random_agent = float(evaluate_random(task, n_agents=4, n_episodes=settings.gt_episodes, seed=settings.seed,
                                             device=settings.device).scores.mean())
    result = FidelityResult(ds.name, task.name, settings, ppo, space, metrics, archs, seconds, protocol_of(task),
                            float(random_agent), ran.get("space_draws"))
    return result, task


def build_benchmark(study: str | os.PathLike, *, results_dir: str | os.PathLike | None = None,
                    name: str | None = None) -> TabularBenchmark:
    """The tabular benchmark of the fidelity study ``study`` (its definition, e.g. ``eval/fidelity_gt.yaml``): the
    proxies from its saved results (:func:`read_fidelity_result`) and every run's score, learning curve and
    seconds from the ground-truth cache. Nothing is trained: a study not run yet, or whose ground truth is not in
    the cache, is :class:`~distillhub.errors.GroundTruthNotCachedError` naming the command that runs it."""
    exp = load_experiment(Path(study))
    result, task = _read(exp, results_dir)
    return benchmark_from_result(result, task=task, study=str(exp.path), name=name or f"nasbench-{exp.name}")
