"""Scale-out benchmark: chunk throughput of the local executor and of Ray with 1 and 2 workers, and Ray's
overhead per task, on this machine.

    python benchmarks/bench_scale.py                      # Atari chunk + Table 1 subset + overhead
    python benchmarks/bench_scale.py --atari-steps 300    # shorter Atari episodes
    python benchmarks/bench_scale.py --tiny               # seconds, for CI (cart-pole only)
    python benchmarks/bench_scale.py --no-ray             # the local executor's rows only

Local rows: ``in process`` (one thread, ``--workers 1``); ``2 threads`` (the evaluator before issue 13:
one process on every core's thread, so its scores may differ in the last bits on MuJoCo); ``auto`` (the
command line's default: this process and a helper process per other core), cold (its first run in a
process, helper start included, as every ``distillhub eval`` is) and warm (the helpers kept).

The Atari workload is one cell of the authors' Centipede set (``rl2sl/centipede-k10``; needs
``DISTILLHUB_MIRROR``) or any Atari dataset given with ``--atari``: ``--chunks`` chunks of 2 learners x
1 episode, each episode cut at ``--atari-steps`` agent steps. The Table 1 subset is four 100 x 100 cells
of ``cartpole-2d-k3`` (one chunk each). Every executor's scores are checked equal to the local ones.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd


def _noop(i: int) -> int:
    return i


def _workload(name: str, args):
    from distillhub.evaluate.core import plan_cell
    from distillhub.registry import load_dataset

    if name == "atari":
        ds = load_dataset(args.atari)
        n = 2 * args.chunks
        return [plan_cell(ds, "lambda", n_learners=n, n_episodes=1, max_envs=2, max_steps=args.atari_steps, seed=0)]
    ds = load_dataset("cartpole-2d-k3")
    n, m = (100, 100) if not args.tiny else (10, 10)
    return [plan_cell(ds, d, n_learners=n, n_episodes=m, seed=0) for d in ("lambda", "xe", "ortho-1", "xe-1")]


def _time(plans, executor) -> tuple[float, np.ndarray]:
    from distillhub.evaluate.core import run_cells

    start = time.perf_counter()
    cells = run_cells(plans, executor)
    return time.perf_counter() - start, np.concatenate([c.scores for c in cells])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--atari", default="rl2sl/centipede-k10", help="Atari dataset of the Atari workload")
    ap.add_argument("--atari-steps", type=int, default=600, help="agent steps per Atari episode (--max-steps)")
    ap.add_argument("--chunks", type=int, default=8, help="chunks (of 2 learners) in the Atari workload")
    ap.add_argument("--tasks", type=int, default=200, help="empty Ray tasks for the overhead measurement")
    ap.add_argument("--tiny", action="store_true", help="cart-pole only, tiny cells (CI)")
    ap.add_argument("--no-ray", action="store_true", help="time the local executor only")
    args = ap.parse_args()

    from distillhub.errors import DistillhubError
    from distillhub.executors import LocalExecutor, get_executor

    workloads = ["table1-subset"] if args.tiny else ["table1-subset", "atari"]
    plans = {}
    for w in list(workloads):
        try:
            plans[w] = _workload(w, args)
        except DistillhubError as e:  # no mirror for the authors' Centipede: say so, time the rest
            print(f"skipping the {w} workload: {e}")
            workloads.remove(w)
    rows = []
    reference = {}
    import torch

    from distillhub.evaluate import core
    from distillhub.executors.local import usable_cores

    for w in workloads:
        n = sum(p.n_chunks for p in plans[w])
        seconds, scores = _time(plans[w], LocalExecutor())
        reference[w] = scores
        rows.append({"workload": w, "executor": "local, in process (1 thread)", "chunks": n, "seconds": seconds,
                     "chunks/s": n / seconds, "same scores": True})
        threads = torch.get_num_threads()
        torch.set_num_threads(usable_cores())
        try:
            with core.chunk_threads(0):  # each chunk on the process's threads, as before issue 13
                seconds, scores = _time(plans[w], LocalExecutor())
        finally:
            torch.set_num_threads(threads)
        rows.append({"workload": w, "executor": f"local, in process ({usable_cores()} threads, before #13)", "chunks": n,
                     "seconds": seconds, "chunks/s": n / seconds, "same scores": _same(scores, reference[w])})
        for when in ("cold", "warm"):
            if when == "cold":
                from distillhub.executors.local import _discard_pool

                _discard_pool()
            seconds, scores = _time(plans[w], LocalExecutor(processes="auto"))
            rows.append({"workload": w, "executor": f"local, auto ({when}: default)", "chunks": n, "seconds": seconds,
                         "chunks/s": n / seconds, "same scores": _same(scores, reference[w])})
    overhead = {}
    for workers in () if args.no_ray else (1, 2):
        import ray

        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        try:
            ex = get_executor("ray")
            for w in workloads:
                _time(plans[w][:1], ex)  # warm-up: workers started, torch and the environments imported
                seconds, scores = _time(plans[w], ex)
                n = sum(p.n_chunks for p in plans[w])
                rows.append({"workload": w, "executor": f"ray, {workers} worker(s)", "chunks": n, "seconds": seconds,
                             "chunks/s": n / seconds, "same scores": _same(scores, reference[w])})
            start = time.perf_counter()
            ex.run([_job(i) for i in range(args.tasks)])
            overhead[workers] = (time.perf_counter() - start) / args.tasks * 1000
        finally:
            ray.shutdown()
    df = pd.DataFrame(rows)
    for w in workloads:
        if not args.no_ray:
            base = df[(df.workload == w) & (df.executor == "ray, 1 worker(s)")]["chunks/s"].iloc[0]
            df.loc[df.workload == w, "vs ray 1 worker"] = df[df.workload == w]["chunks/s"] / base
        before = df[(df.workload == w) & df.executor.str.contains("before")]["chunks/s"].iloc[0]
        df.loc[df.workload == w, "vs before #13"] = df[df.workload == w]["chunks/s"] / before
    print(df.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    for workers, ms in overhead.items():
        print(f"Ray overhead: {ms:.1f} ms per empty task ({args.tasks} tasks, {workers} worker(s))")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(a, b, equal_nan=True))


def _job(i: int):
    from distillhub.executors import Job

    return Job(_noop, (i,), label=f"noop {i}", num_cpus=1)


if __name__ == "__main__":
    main()
