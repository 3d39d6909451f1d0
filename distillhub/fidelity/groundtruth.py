"""Ground truth by RL: every architecture trained with PPO for a fixed budget, several seeds, scored,
and cached on disk so that any dataset of the same task reuses it.

A result is keyed by (task, learner spec, PPO settings, environment steps, seed, scoring episodes,
protocol version) and stored as one small JSON file under ``$DISTILLHUB_CACHE/groundtruth/<task>/``.
Because a policy trained in a batch is bit for bit the policy trained alone (:mod:`.ppo`), a cached
result does not depend on which other architectures were trained beside it, so studies of different
spaces, sizes or datasets share their entries.

The missing policies are packed into chunks of about ``chunk`` policies (the seeds of an architecture
stay together: they are one stack), balanced by their cost (multiply-adds per step), and each chunk is one
batched run, a job of an executor (:mod:`distillhub.executors`): with ``jobs > 1`` the local one runs the
chunks in that many worker processes, each on one torch thread; ``executor="ray"`` runs them as Ray tasks.
A chunk's results are cached as soon as it ends, so an interrupted study resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from distillhub.errors import DistillhubError, InvalidSettingsError
from distillhub.executors.base import Executor
from distillhub.fidelity.batched_ppo import train_policies
from distillhub.fidelity.ppo import PPOConfig, check_trainable, effective_config, shape_key, train_one
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import check_device
from distillhub.safeload import read_json
from distillhub.tasks import Task, task_from_dict

__all__ = ["GT_PROTOCOL", "cache_dir", "cache_key", "cached_runs", "curve_area", "ground_truth"]

GT_PROTOCOL = "batched-ppo-v1"  # bump when training or scoring changes meaning: old entries stop matching
ONE_BY_ONE_PROTOCOL = "ppo-run-v1"  # MuJoCo and gym: `distillhub rl`'s PPORun, one policy per job


def protocol_of(task: Task) -> str:
    """How ``task``'s ground truth is trained: batched on N-D cart-pole, one ``PPORun`` per policy elsewhere."""
    return GT_PROTOCOL if task.impl.batched_ppo else ONE_BY_ONE_PROTOCOL


def cache_dir(task: Task) -> Path:
    from distillhub.registry.cache import cache_root

    return cache_root() / "groundtruth" / task.name


def cache_key(task: Task, spec: LearnerSpec, seed: int, *, env_steps: int, config: PPOConfig, episodes: int,
              device: str = "cpu") -> dict[str, Any]:
    """Everything a cached result depends on (``env_steps`` as trained: whole rollouts). A non-CPU device is
    part of the key (its float arithmetic differs in the last bits); CPU keys are what they always were."""
    key = {"protocol": protocol_of(task), "task": task.name, "env_id": task.env_id, "env_kwargs": dict(task.env_kwargs),
           "spec": str(spec), "seed": int(seed), "env_steps": config.epochs_for(env_steps) * config.rollout_steps,
           "ppo": config.to_dict(), "episodes": int(episodes)}
    kind = check_device(device).type
    if kind != "cpu":
        key["device"] = kind
    return key


def _path(task: Task, key: dict[str, Any]) -> Path:
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]
    return cache_dir(task) / f"{digest}.json"


MAX_ENTRY_BYTES = 64 << 20
"""Largest ground-truth cache entry read: a return per scored episode and one per PPO epoch, about 20 bytes each
(a million episodes are 20 MB); a bigger file there is not an entry distillhub wrote."""


def _read(path: Path, key: dict[str, Any]) -> dict[str, Any] | None:
    """The cached entry at ``path`` if it is the one for ``key``; None for a miss, and for an entry that cannot be
    read within :mod:`distillhub.safeload`'s bounds (a FIFO, a huge or deeply nested file: trained again)."""
    if not path.exists():
        return None
    try:
        entry = read_json(path, kind="ground-truth cache entry", max_bytes=MAX_ENTRY_BYTES)
    except DistillhubError:
        return None
    return entry if isinstance(entry, dict) and entry.get("key") == key else None


def _write(path: Path, entry: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(entry, f)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _cost(spec: LearnerSpec, task: Task) -> float:
    return spec.flops(task.obs_dim, task.n_actions) + 2 * 4_800  # + the critic's, about the same for all


def _chunks(task: Task, members: list[tuple[LearnerSpec, int]], chunk: int) -> list[list[tuple[LearnerSpec, int]]]:
    """Members packed into chunks of at most ``chunk`` policies (one shape stays in one chunk where it
    fits), largest cost first, each into the cheapest chunk with room (longest-processing-time packing)."""
    by_shape: dict[tuple, list[tuple[LearnerSpec, int]]] = defaultdict(list)
    for m in members:
        by_shape[shape_key(m[0])].append(m)
    pieces = []
    for group in by_shape.values():
        for i in range(0, len(group), chunk):
            pieces.append(group[i : i + chunk])
    pieces.sort(key=lambda p: -sum(_cost(s, task) for s, _ in p))
    n = max(1, math.ceil(len(members) / chunk))
    bins: list[list[tuple[LearnerSpec, int]]] = [[] for _ in range(n)]
    load = [0.0] * n
    for piece in pieces:
        fits = [i for i in range(n) if len(bins[i]) + len(piece) <= chunk] or [min(range(n), key=lambda i: len(bins[i]))]
        i = min(fits, key=lambda j: load[j])
        bins[i] += piece
        load[i] += sum(_cost(s, task) for s, _ in piece)
    return [b for b in bins if b]


def _train_chunk(task_dict: dict, members: list[tuple[str, int]], env_steps: int, config: dict, episodes: int,
                 device: str = "cpu", report=None) -> list[dict]:
    """An executor's job: one chunk, trained and scored (plain data in and out)."""
    task = task_from_dict(task_dict)
    on_epoch = None if report is None else (lambda e, total: report(f"rollout {e}/{total}"))
    cfg = PPOConfig(**config)
    if not task.impl.batched_ppo:  # MuJoCo, gym: one PPORun per policy
        results = [train_one(task, LearnerSpec.parse(s), seed, env_steps=env_steps, config=cfg, episodes=episodes,
                             device=device, on_epoch=on_epoch) for s, seed in members]
    else:
        results = train_policies(task, [(LearnerSpec.parse(s), seed) for s, seed in members], env_steps=env_steps,
                                 config=cfg, episodes=episodes, on_epoch=on_epoch, device=device)
    return [{"spec": str(r.spec), "seed": r.seed, "score": r.score, "returns": r.returns,
             "train_returns": r.train_returns, "env_steps": r.env_steps, "seconds": r.seconds} for r in results]


def ground_truth(
    task: Task,
    specs: Sequence[LearnerSpec | str],
    *,
    seeds: int | Sequence[int] = 3,
    env_steps: int = 100_000,
    config: PPOConfig | None = None,
    episodes: int = 20,
    jobs: int = 1,
    chunk: int = 48,
    cache: bool = True,
    progress: bool = False,
    executor: str | Executor | None = None,
    device: str = "cpu",
) -> pd.DataFrame:
    """Each architecture of ``specs`` trained by PPO on ``task`` for ``env_steps`` environment steps
    with each seed of ``seeds`` (an int ``n`` means seeds ``0..n-1``), then scored over ``episodes``
    episodes with sampled actions. One row per (spec, seed): ``spec, seed, score, train_return,
    env_steps, seconds, cached`` and ``auc`` (:func:`curve_area` of the cached training curve, so entries
    written before it was reported give it too); cached results are read, missing ones trained and written."""
    check_trainable(task)
    config = effective_config(task, config or PPOConfig())  # MuJoCo/gym: the family's PPO defaults where not given
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list:
        raise InvalidSettingsError("ground truth needs at least one seed")
    if not isinstance(env_steps, int) or env_steps < 1:
        raise InvalidSettingsError(f"the PPO budget must be a positive number of environment steps, got {env_steps!r}")
    if not isinstance(episodes, int) or episodes < 1:
        raise InvalidSettingsError(f"ground-truth scoring needs at least one episode, got {episodes!r}")
    if jobs < 1 or chunk < 1:
        raise InvalidSettingsError(f"jobs and chunk must be positive, got {jobs} and {chunk}")
    parsed = [LearnerSpec.parse(s) if isinstance(s, str) else s for s in specs]
    wanted = list(dict.fromkeys((s, seed) for s in parsed for seed in seed_list))
    found: dict[tuple[str, int], dict[str, Any]] = {}
    keys = {}
    for spec, seed in wanted:
        key = keys[(str(spec), seed)] = cache_key(task, spec, seed, env_steps=env_steps, config=config, episodes=episodes,
                                                  device=device)
        entry = _read(_path(task, key), key) if cache else None
        if entry is not None:
            found[(str(spec), seed)] = {**entry, "cached": True}
    missing = [(s, seed) for s, seed in wanted if (str(s), seed) not in found]
    if missing:
        # one batched run per chunk on cart-pole; elsewhere one PPORun per job, so each is cached as it ends
        chunks = _chunks(task, missing, chunk) if task.impl.batched_ppo else [[m] for m in missing]

        def store(rows: list[dict]) -> None:
            for r in rows:
                key = keys[(r["spec"], r["seed"])]
                entry = {"key": key, **{k: r[k] for k in ("score", "returns", "train_returns", "env_steps", "seconds")}}
                if cache:
                    _write(_path(task, key), entry)
                found[(r["spec"], r["seed"])] = {**entry, "cached": False}

        from distillhub.executors import Job, get_executor

        runner = get_executor(executor if executor is not None else "local", workers=jobs if executor is None else None)
        gpus = 1.0 if check_device(device).type == "cuda" else 0.0
        unit = "chunk" if task.impl.batched_ppo else "policy"

        def label(i: int, c: list[tuple[LearnerSpec, int]]) -> str:
            if task.impl.batched_ppo:
                return f"chunk {i + 1}/{len(chunks)} ({len(c)} policies)"
            return f"policy {i + 1}/{len(chunks)}: {c[0][0]} seed {c[0][1]}"

        work = [Job(_train_chunk, (task.to_dict(), [(str(s), seed) for s, seed in c], env_steps, config.to_dict(), episodes),
                    {"device": str(device)}, label=label(i, c), report="report", num_gpus=gpus) for i, c in enumerate(chunks)]
        runner.run(work, desc=f"PPO ground truth ({task.name})", unit=unit, progress=progress,
                   on_done=lambda i, rows: store(rows))  # each chunk cached as it lands: an interruption keeps it
    rows = []
    for spec, seed in wanted:
        e = found[(str(spec), seed)]
        curve = e.get("train_returns") or []  # every entry holds it; an entry without one reads as no curve
        tr = [v for v in curve if v is not None and not math.isnan(v)]
        rows.append({"spec": str(spec), "seed": seed, "score": e["score"], "train_return": tr[-1] if tr else float("nan"),
                     "auc": curve_area(curve), "env_steps": e["env_steps"], "seconds": e["seconds"],
                     "cached": e["cached"]})
    return pd.DataFrame(rows)


def cached_runs(
    task: Task,
    specs: Sequence[LearnerSpec | str],
    *,
    seeds: int | Sequence[int],
    env_steps: int,
    config: PPOConfig | None = None,
    episodes: int = 20,
    device: str = "cpu",
    study: str | None = None,
) -> dict[tuple[str, int], dict[str, Any]]:
    """The cached ground-truth entries of every (spec, seed) of ``specs`` x ``seeds``, read only: nothing is
    trained. Keyed by ``(spec string, seed)``, each entry holds ``score``, ``returns``, ``train_returns`` (the PPO
    training return per rollout, None where no episode ended), ``env_steps`` and ``seconds``. The settings are
    :func:`ground_truth`'s, so a study's entries are found with the study's own settings. A missing entry is
    :class:`~distillhub.errors.GroundTruthNotCachedError`, naming ``study`` (the run that writes it)."""
    from distillhub.errors import GroundTruthNotCachedError

    config = effective_config(task, config or PPOConfig())
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    found: dict[tuple[str, int], dict[str, Any]] = {}
    missing: list[tuple[str, int]] = []
    for spec in dict.fromkeys(LearnerSpec.parse(s) if isinstance(s, str) else s for s in specs):
        for seed in seed_list:
            key = cache_key(task, spec, seed, env_steps=env_steps, config=config, episodes=episodes, device=device)
            entry = _read(_path(task, key), key)
            if entry is None:
                missing.append((str(spec), seed))
            else:
                found[(str(spec), seed)] = entry
    if missing:
        run = f"run the study first (`distillhub table {study}` trains what is missing and resumes from the cache)" \
            if study else "run the fidelity study that trains them first"
        raise GroundTruthNotCachedError(
            f"{len(missing)} of {len(missing) + len(found)} ground-truth runs of {task.name} are not in the cache "
            f"{cache_dir(task)} (first: {missing[0][0]} seed {missing[0][1]}, {env_steps:,} PPO steps): {run}",
            study=study, missing=len(missing))
    return found


def curve_area(train_returns: Sequence[float | None]) -> float:
    """The area under a PPO learning curve, per rollout: the mean over the rollouts of the training return, a
    rollout where no episode ended (NaN) taking the last value before it (the curve is a step function of the
    episodes that ended), the rollouts before the first ended episode left out. NaN for a curve without one.
    This is the second target a NAS user asks about: how fast an architecture learns, not only where it ends."""
    values, last = [], float("nan")
    for v in train_returns:
        if v is not None and not math.isnan(v):
            last = float(v)
        if not math.isnan(last):
            values.append(last)
    return float(sum(values) / len(values)) if values else float("nan")
