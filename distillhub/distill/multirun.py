"""Several training runs as executor jobs: seeds (``--seeds 0..4``) and Table 2's encoder ladder.

Each run has its own folder and is resumable there; the jobs are independent (seeds) or a chain
(the ladder: level ``l`` starts from level ``l+1``'s dataset, a job that needs the job before it). A job
resumes its own checkpoint when it finds one, so a job that Ray retries after its worker died continues
where that worker's last checkpoint left it; whether a folder may be resumed at all is decided once,
before any job starts (:func:`check_folders`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from distillhub.errors import DistillhubError
from distillhub.executors.base import Job

__all__ = ["MAX_RUNS", "check_folders", "ladder_jobs", "parse_levels", "parse_seeds", "run_one", "seed_jobs",
           "summarise_runs"]

MAX_RUNS = 1000
"""Most runs one ``--seeds`` may start (each is a run folder and a full training run; ``0..100000`` is a typo)."""


def parse_seeds(text: str) -> list[int]:
    """``0..4`` (inclusive), ``0,3,7`` or ``5``: a list of distinct non-negative seeds, in order."""
    return _int_list(text, "--seeds", "0..4 or 0,1,2")


def parse_levels(text: str) -> list[int]:
    """The ladder's encoder levels, ``4..0`` or ``4,3,2``: each between 0 and 5, from the top down."""
    levels = _int_list(text, "--ladder", "4..0 or 4,3,2")
    if any(not 0 <= v <= 5 for v in levels) or levels != sorted(levels, reverse=True):
        raise DistillhubError(f"--ladder takes encoder levels between 0 and 5 from the top down (4..0), got `{text}`")
    return levels


def _int_list(text: str, flag: str, example: str) -> list[int]:
    out: list[int] = []
    try:
        for part in text.split(","):
            a, sep, b = part.strip().partition("..")
            lo, hi = int(a), int(b) if sep else int(a)
            step = 1 if hi >= lo else -1
            if len(out) + abs(hi - lo) + 1 > MAX_RUNS:  # counted before the list is built
                raise DistillhubError(f"{flag} `{text}` names more than {MAX_RUNS} runs; name at most {MAX_RUNS} "
                                      "(each is a training run of its own)")
            out += range(lo, hi + step, step)
    except ValueError:
        raise DistillhubError(f"{flag} must be integers like {example}, got `{text}`") from None
    if not out or any(v < 0 for v in out) or len(set(out)) != len(out):
        raise DistillhubError(f"{flag} must be distinct non-negative integers like {example}, got `{text}`")
    return out


def run_one(algorithm: str, settings: Any, out: str, progress: bool = False) -> dict[str, Any]:
    """One run, in ``out`` (resumed from its checkpoint if it has one): PPMO (``distill``) or PPO
    (``rl``). Returns the run's summary (``out``, ``name``, ``epochs``, ``seconds`` and ``result``)."""
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.ppo import PPORun

    run: PPMORun | PPORun
    if algorithm == "ppmo":
        run = PPMORun(settings, out)
        ds = run.run(resume=run.checkpoint_path.exists(), progress=progress)
        result, name, dataset = ds.card.meta["results"][-1], ds.name, str(Path(out) / "dataset")
    else:
        run = PPORun(settings, out)
        res = run.run(resume=run.checkpoint_path.exists(), progress=progress)
        result, name, dataset = {"distribution": "ppo", **res}, f"ppo-{run.task.name}", ""
    return {"out": str(out), "name": name, "dataset": dataset, "seed": settings.seed, "epochs": run.epoch,
            "seconds": round(run.elapsed, 1), "result": result}


def run_after(previous: dict[str, Any], algorithm: str, settings: Any, out: str) -> dict[str, Any]:
    """:func:`run_one`, initialised from the ``previous`` run's dataset (the next rung of the ladder)."""
    return run_one(algorithm, dataclasses.replace(settings, init_from=previous["dataset"]), out)


def seed_jobs(algorithm: str, settings: Any, seeds: list[int], base: Path, *, num_gpus: float = 0.0) -> list[Job]:
    """One job per seed, each in ``BASE-s<seed>``, holding one CPU (torch on the run's ``threads``)."""
    return [Job(run_one, (algorithm, dataclasses.replace(settings, seed=s), str(seed_folder(base, s))),
                label=f"seed {s}", num_cpus=max(1, settings.threads), num_gpus=num_gpus) for s in seeds]


def seed_folder(base: Path, seed: int) -> Path:
    return base.with_name(f"{base.name}-s{seed}")


def ladder_jobs(settings: Any, levels: list[int], folder: Any, *, num_gpus: float = 0.0) -> list[Job]:
    """Table 2's encoder ladder: PPMO at each of ``levels`` in turn, each rung initialised from the one above
    (the first from ``settings.init_from``, if any); ``folder(level)`` names each rung's run folder."""
    jobs = []
    for i, level in enumerate(levels):
        s = dataclasses.replace(settings, encoder_level=level)
        if i == 0:
            jobs.append(Job(run_one, ("ppmo", s, str(folder(level))), label=f"level {level}",
                            num_cpus=max(1, s.threads), num_gpus=num_gpus))
        else:
            jobs.append(Job(run_after, ("ppmo", s, str(folder(level))), label=f"level {level}", needs=(i - 1,),
                            num_cpus=max(1, s.threads), num_gpus=num_gpus))
    return jobs


def check_folders(jobs: list[Job], *, resume: bool) -> None:
    """Without ``--resume``, refuse before anything starts if a run folder already holds a checkpoint."""
    if resume:
        return
    taken = [f for f in (Path(j.args[2]) for j in jobs) if (f / "checkpoint.pt").exists()]
    if taken:
        raise DistillhubError(f"{', '.join(map(str, taken))} already hold a run: pass --resume to continue them, "
                              "or choose another --out")


def summarise_runs(summaries: list[dict[str, Any]]) -> dict[str, float]:
    """Mean and (sample) standard deviation over runs of their final results' means."""
    import statistics

    means = [float(s["result"]["mean"]) for s in summaries]
    return {"n_runs": len(means), "mean": statistics.fmean(means),
            "std": statistics.stdev(means) if len(means) > 1 else 0.0}
