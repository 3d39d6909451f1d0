"""A task's reference scores (the uniform random agent, an RL agent) and scores normalised by them.

``normalised = 100 * (score - random) / (reference - random)``: 0 is the random agent's score, 100 the RL
reference's, as Atari's human-normalised scores are read. The reference points are package data
(``registry/references.json``), written by ``scripts/make_references.py`` from the committed results
(``eval/results/*.json`` and the definitions in ``eval/*.yaml``), never typed by hand; each point says
where it was read. A task with no RL reference (N-D cart-pole: nobody trained PPO on it here, and the
paper's Table 1 has no RL column) gets no normalised score, and :class:`Normalised` says why; so does a
task whose RL reference lies within the random agent's spread (Pong and Space Invaders at this project's
budgets), where the ratio would only scale noise.

Which pair normalises: the paper's random agent and RL where both are published (fixed numbers that
every reader can compare against), else ours. Both are listed wherever a score is shown.

This module sits low in the stack: it imports nothing from distillhub but :mod:`distillhub.errors` and
:mod:`distillhub.safeload` (which reads the file within its size and depth bounds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from distillhub.errors import DistillhubError
from distillhub.safeload import read_json

__all__ = [
    "FORMULA",
    "REFERENCES_FORMAT",
    "Normalised",
    "ReferencePoint",
    "TaskReferences",
    "load_references",
    "normalise",
    "recorded_result",
    "references_for",
]

REFERENCES_FORMAT = 1
FORMULA = "100 * (score - random) / (reference - random)"
_ORIGINS = ("paper", "ours")  # the order in which a pair is chosen


@dataclass(frozen=True)
class ReferencePoint:
    """One reference score of a task: ``kind`` ``random`` or ``rl``, ``origin`` ``ours`` or ``paper``."""

    kind: str
    origin: str
    mean: float
    std: float | None = None
    algorithm: str = ""
    n_learners: int | None = None
    n_episodes: int | None = None
    source: str = ""
    """Where the number was read: ``eval/results/table4.json: Hopper-v4, RL (PPO)``."""

    @property
    def label(self) -> str:
        """``PPO (paper)`` or ``random agent (ours)``."""
        what = "random agent" if self.kind == "random" else (self.algorithm.upper() or "RL")
        return f"{what} ({self.origin})"

    @property
    def text(self) -> str:
        """``PPO (paper) 1441.0 ± 532.0``."""
        spread = f" ± {self.std:.1f}" if self.std is not None else ""
        return f"{self.label} {self.mean:.1f}{spread}"

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str) -> ReferencePoint:
        try:
            mean = float(d["mean"])
            std = None if d.get("std") is None else float(d["std"])
            point = cls(kind=str(d["kind"]), origin=str(d["origin"]), mean=mean, std=std,
                        algorithm=str(d.get("algorithm") or ""), n_learners=_int(d.get("n_learners")),
                        n_episodes=_int(d.get("n_episodes")), source=str(d.get("source") or ""))
        except (KeyError, TypeError, ValueError) as exc:
            raise DistillhubError(f"{where}: a malformed reference point ({exc.__class__.__name__}: {exc}); "
                                  "regenerate it with `python scripts/make_references.py`") from None
        if point.kind not in ("random", "rl") or point.origin not in _ORIGINS or not math.isfinite(mean):
            raise DistillhubError(f"{where}: a reference point needs kind random/rl, origin ours/paper and a finite "
                                  "mean; regenerate it with `python scripts/make_references.py`")
        return point

    def to_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if v not in (None, "")}


def _int(v: Any) -> int | None:
    return None if v is None else int(v)


@dataclass(frozen=True)
class TaskReferences:
    """Every reference point recorded for one task (its short name, e.g. ``hopper``, ``cartpole-2d``)."""

    task: str
    points: tuple[ReferencePoint, ...] = ()

    def of(self, kind: str, origin: str | None = None) -> list[ReferencePoint]:
        return [p for p in self.points if p.kind == kind and (origin is None or p.origin == origin)]

    def pair(self) -> tuple[ReferencePoint, ReferencePoint] | None:
        """The (random, RL) pair that normalises: both the paper's, else both ours, else any random with any RL."""
        for origin in _ORIGINS:
            random, rl = self.of("random", origin), self.of("rl", origin)
            if random and rl:
                return random[0], rl[0]
        random, rl = self.of("random"), self.of("rl")
        return (random[0], rl[0]) if random and rl else None


@dataclass(frozen=True)
class Normalised:
    """A score normalised by its task's references, or (``value`` None) the reason it cannot be."""

    task: str
    value: float | None
    random: ReferencePoint | None = None
    reference: ReferencePoint | None = None
    reason: str = ""

    @property
    def label(self) -> str:
        """The reference it was normalised by (``PPO (paper) 1441.0 vs random agent (paper) 21.0``), or the reason
        there is no value."""
        if self.random is None or self.reference is None or (self.value is None and self.reason):
            return self.reason
        return f"{self.reference.label} {self.reference.mean:.1f} vs {self.random.label} {self.random.mean:.1f}"


def _default_path() -> Path:
    return Path(str(resources.files("distillhub").joinpath("registry/references.json")))


@lru_cache(maxsize=4)
def _read(path: str, stamp: float) -> dict[str, TaskReferences]:
    data = read_json(path, kind="references file", error=lambda m: DistillhubError(
        f"{m}; reinstall distillhub, or regenerate it from the committed results with "
        "`python scripts/make_references.py`"))
    if not isinstance(data, dict) or data.get("format") != REFERENCES_FORMAT or not isinstance(data.get("tasks"), dict):
        raise DistillhubError(f"{path} is not a format-{REFERENCES_FORMAT} references file; regenerate it with "
                              "`python scripts/make_references.py`")
    out = {}
    for task, points in data["tasks"].items():
        if not isinstance(points, list):
            raise DistillhubError(f"{path}: task {task!r} must list its reference points; regenerate the file with "
                                  "`python scripts/make_references.py`")
        out[task] = TaskReferences(task, tuple(ReferencePoint.from_dict(p, f"{path}: {task}") for p in points))
    return out


def load_references(path: str | Path | None = None) -> dict[str, TaskReferences]:
    """Every task's reference points, by task name (the package's ``registry/references.json``, or ``path``)."""
    p = Path(path) if path is not None else _default_path()
    try:
        stamp = p.stat().st_mtime
    except OSError:
        stamp = 0.0
    return dict(_read(str(p), stamp))


def references_for(task: str, references: dict[str, TaskReferences] | None = None) -> TaskReferences:
    """The reference points of ``task`` (none recorded: an empty :class:`TaskReferences`)."""
    refs = load_references() if references is None else references
    return refs.get(task) or TaskReferences(task)


def normalise(task: str, score: float | None, references: dict[str, TaskReferences] | None = None) -> Normalised:
    """``score`` normalised by ``task``'s reference pair (:meth:`TaskReferences.pair`), or why it is not."""
    refs = references_for(task, references)
    pair = refs.pair()
    if pair is None:
        have = refs.of("random")
        also = f" (random agent {have[0].mean:.1f})" if have else ""
        missing = "RL reference" if have else "random-agent or RL reference"
        return Normalised(task, None, reason=f"no {missing} recorded for {task}{also}: no normalised score")
    random, rl = pair
    if score is None or not math.isfinite(score):
        return Normalised(task, None, random, rl, reason="no score to normalise")
    if abs(rl.mean - random.mean) <= (random.std or 0.0):  # a reference inside the random agent's spread scales noise
        return Normalised(task, None, random, rl, reason=(
            f"{task}'s RL reference, {rl.text}, is within the random agent's spread ({random.text}): "
            "too close to normalise by"))
    return Normalised(task, 100.0 * (score - random.mean) / (rl.mean - random.mean), random, rl)


def recorded_result(meta: dict[str, Any]) -> dict[str, Any] | None:
    """The result a card is listed by: its ``lambda`` row, else its first row with a mean, else None."""
    rows = [r for r in meta.get("results") or [] if isinstance(r, dict) and isinstance(r.get("mean"), (int, float))
            and not isinstance(r.get("mean"), bool)]
    return next((r for r in rows if r.get("distribution") == "lambda"), rows[0] if rows else None)
