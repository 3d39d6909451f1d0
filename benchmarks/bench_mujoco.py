"""MuJoCo benchmark: seconds per evaluator cell and per PPMO meta-epoch on gymnasium's environments
(``DISTILLHUB_MUJOCO_BACKEND=gymnasium``) and on distillhub's ``mj_step`` batches (``mjbatch``), in one run.

Cells: ``lambda`` on the bundled ``hopper-k64`` and ``halfcheetah-k64``, 20 learners x 5 episodes, seed 0.
Meta-epochs: ``distillhub distill mujoco --env Hopper-v4 --k 64`` with the family defaults (10 environments x
200 steps a meta-epoch), ``--warmup`` untimed and ``--epochs`` timed. The backends take turns, ``--repeats``
times, on one torch thread; each row gives the median and the range. Both backends must compute the same
numbers: the script checks the cell scores and the datasets after the meta-epochs are identical.

    python benchmarks/bench_mujoco.py [--repeats 3] [--epochs 3] [--warmup 1] [--cells hopper-k64,halfcheetah-k64]

Timings on a shared machine are noisy: the load average is printed with them; compare rows of one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable

import numpy as np
import pandas as pd
import torch

from distillhub.envs.mjbatch import BACKEND_VAR

BACKENDS = ("gymnasium", "mjbatch")


def with_backend(backend: str, fn: Callable[[], object]) -> tuple[float, object]:
    """``fn()`` with ``backend`` chosen for every MuJoCo env it makes; its seconds and result."""
    old = os.environ.get(BACKEND_VAR)
    os.environ[BACKEND_VAR] = backend
    try:
        t0 = time.perf_counter()
        out = fn()
        return time.perf_counter() - t0, out
    finally:
        if old is None:
            del os.environ[BACKEND_VAR]
        else:
            os.environ[BACKEND_VAR] = old


def cell(name: str) -> Callable[[], object]:
    from distillhub.api import load
    from distillhub.evaluate.core import evaluate

    ds = load(name)
    return lambda: evaluate(ds, "lambda", n_learners=20, n_episodes=5, seed=0).scores


def meta_epochs(warmup: int, epochs: int, tmp: str) -> Callable[[], object]:
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings, family_defaults

    def go():
        s = PPMOSettings(**{**family_defaults(PPMOSettings, "mujoco"), "family": "mujoco", "env": "Hopper-v4", "k": 64})
        run = PPMORun(s, tmp)
        try:
            for _ in range(warmup):
                run.meta_epoch()
            t0 = time.perf_counter()
            for _ in range(epochs):
                run.meta_epoch()
            per_epoch = (time.perf_counter() - t0) / epochs
        finally:
            run.env.close()
        return per_epoch, [t.detach().clone() for t in run.data.tensors().values()]

    return go


def same(a: object, b: object) -> bool:
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and torch.equal(a, b)
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--cells", default="hopper-k64,halfcheetah-k64")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs: list[tuple[str, Callable[[], object]]] = [
            (f"cell {n} lambda 20x5", cell(n)) for n in args.cells.split(",") if n]
        jobs.append(("PPMO Hopper-v4 k=64 meta-epoch", meta_epochs(args.warmup, args.epochs, tmp)))
        for label, job in jobs:
            times: dict[str, list[float]] = {b: [] for b in BACKENDS}
            results: dict[str, object] = {}
            for _ in range(args.repeats):
                for b in BACKENDS:
                    seconds, out = with_backend(b, job)
                    if isinstance(out, tuple):  # a meta-epoch job times its epochs itself
                        seconds, out = out
                    times[b].append(seconds)
                    if b in results and not same(results[b], out):
                        raise SystemExit(f"{label}: {b} is not deterministic")
                    results[b] = out
            identical = same(results["gymnasium"], results["mjbatch"])
            for b in BACKENDS:
                t = np.array(times[b])
                rows.append({"what": label, "backend": b, "median_s": np.median(t), "min_s": t.min(), "max_s": t.max(),
                             "identical": identical})
            speedup = np.median(times["gymnasium"]) / np.median(times["mjbatch"])
            rows[-1]["speedup"] = speedup
            print(f"{label}: gymnasium {np.median(times['gymnasium']):.2f} s, mjbatch {np.median(times['mjbatch']):.2f} s "
                  f"({speedup:.1f}x), identical: {identical}", flush=True)
    df = pd.DataFrame(rows)
    print(f"\n1 torch thread, {args.repeats} repeats (backends alternating); load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores\n")
    print(df.to_markdown(index=False, floatfmt=".2f"))


if __name__ == "__main__":
    main()
