"""How long a run would need to reach a target: a trend fitted to its periodic evaluations (issue 34).

    python scripts/project_curves.py eval/distillation/hopper-k64=2168 eval/distillation/halfcheetah-k64=2226
    python scripts/project_curves.py runs/ant-k64=3115 --tail 0.5

Each argument is a run folder (its ``curves.csv``: training ``seconds`` and the periodic ``eval_score``) and the
target score. The trend is a straight line in log-time, ``score = a + b * log2(seconds)``, fitted by least squares
to the last ``--tail`` share of the periodic evaluations (the early rise says little about the late slope); ``b``
is the gain per doubling of the training time, and the projection is where the line meets the target. It is a
trend, not a promise: a curve that bends over reaches its target later or never, and "not rising" means the
fitted slope is not positive. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np


def periodic(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """The training seconds and scores of the run's periodic evaluations, in order."""
    with (folder / "curves.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval_score")]
    return (np.array([float(r["seconds"]) for r in rows]), np.array([float(r["eval_score"]) for r in rows]))


def project(seconds: np.ndarray, scores: np.ndarray, target: float, tail: float = 0.5) -> dict:
    """The log-time trend of the last ``tail`` of the evaluations and the training seconds it reaches ``target`` at."""
    keep = max(3, math.ceil(len(scores) * tail))
    t, s = np.log2(np.maximum(seconds[-keep:], 1.0)), scores[-keep:]
    slope, intercept = np.polyfit(t, s, 1)
    at = 2 ** ((target - intercept) / slope) if slope > 0 else math.inf
    return {"evaluations": len(scores), "fitted": keep, "last": float(np.mean(scores[-min(4, len(scores)):])),
            "best": float(scores.max()), "per_doubling": float(slope), "seconds": float(seconds[-1]),
            "target_seconds": float(at)}


def hours(seconds: float) -> str:
    return "not rising" if not math.isfinite(seconds) else f"{seconds / 3600:,.1f} h"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", metavar="FOLDER=TARGET")
    ap.add_argument("--tail", type=float, default=0.5, help="share of the periodic evaluations the trend is fitted to")
    args = ap.parse_args()
    if not 0 < args.tail <= 1:
        ap.error("--tail must be in (0, 1]")
    print("| run | evaluations | training | last 4 | best | gain per doubling | target | projected training |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for item in args.runs:
        folder, sep, target = item.rpartition("=")
        if not sep:
            ap.error(f"`{item}`: give FOLDER=TARGET, e.g. runs/ant-k64=3115")
        seconds, scores = periodic(Path(folder))
        if len(scores) < 3:
            ap.error(f"{folder}: {len(scores)} periodic evaluations, a trend needs at least 3")
        p = project(seconds, scores, float(target), args.tail)
        reached = p["best"] >= float(target)
        print(f"| {Path(folder).name} | {p['evaluations']} (fit: last {p['fitted']}) | {hours(p['seconds'])} | "
              f"{p['last']:,.1f} | {p['best']:,.1f} | {p['per_doubling']:+,.1f} | {float(target):,.0f} | "
              f"{'reached' if reached else hours(p['target_seconds'])} |")


if __name__ == "__main__":
    main()
