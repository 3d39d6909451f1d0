"""Evaluator benchmark: the README's main job (one 100 x 100 lambda cell of the authors' 2-D set) on 1 and 2
workers against its FLOP bound, one cell per distribution, Table 1 before and after the fixed chunks of
evaluation protocol v2, and a naive per-episode loop (one gymnasium env, one learner, step by step) for scale.

    python benchmarks/bench_eval.py            # the single cell on 1 and 2 workers, its FLOP bound, cells, naive loop
    python benchmarks/bench_eval.py --table1   # also Table 1 (60 cells) under protocol v1 and v2, in one run
    python benchmarks/bench_eval.py --load 2   # threads under load: one 100x100 cell on 1 thread and on the
                                               # machine's default, with 2 busy processes beside it

``--load N`` starts N processes that spin on a core each (the shared-machine case), times the lambda
cell with a chunk on one torch thread (what the evaluator does) and on torch's default thread count
(what it did before), each ``--repeats`` times, and prints both; with ``--load 0`` the quiet case.
The rows name OpenMP's wait policy: run ``OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_eval.py --load 2``
to see that the default's loss under load is its threads spinning at barriers (libgomp's default is to
spin): passive threads sleep instead, and two of them then run about as fast as one beside busy processes.
"""

from __future__ import annotations

import argparse
import os
import time
from itertools import pairwise
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

import distillhub.envs  # noqa: F401  (registers the environment)
from distillhub.evaluate.core import evaluate
from distillhub.executors import LocalExecutor
from distillhub.experiments import load_experiment, run_experiment
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward
from distillhub.registry import load_dataset

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT.parent / "shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_2dcp_b3.pt"


def naive_episodes(ds, n_episodes: int) -> float:
    """Seconds per episode of the plain loop: gymnasium env, torch forward per step."""
    g = torch.Generator().manual_seed(0)
    params = MLPStack.init([LearnerSpec()], ds.task.obs_dim, ds.task.n_actions, g).trained(ds.x, ds.y, ds.inner_lr).params
    env = gym.make("distillhub/NDCartPole-v0", dims=ds.task.env_kwargs["dims"])
    start = time.perf_counter()
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=ep)
        done = False
        while not done:
            with torch.no_grad():
                logits = mlp_forward(params, torch.as_tensor(obs)[None, None], "tanh")[0, 0]
            a = int(torch.multinomial(torch.softmax(logits, -1), 1, generator=g))
            obs, _, term, trunc, _ = env.step(a)
            done = term or trunc
    return (time.perf_counter() - start) / n_episodes


def matmul_rate(shape: tuple[int, int, int, int], repeats: int = 50) -> float:
    """GFLOP/s of one thread on a batched matmul ``[b, m, k] @ [b, k, n]`` (``shape`` = b, m, k, n)."""
    b, m, k, n = shape
    x, w = torch.randn(b, m, k), torch.randn(b, k, n)
    torch.bmm(x, w)
    start = time.perf_counter()
    for _ in range(repeats):
        torch.bmm(x, w)
    return 2 * b * m * k * n * repeats / (time.perf_counter() - start) / 1e9


def cell_flops(ds, result) -> dict[str, float]:
    """The arithmetic of a cart-pole cell: every agent step's forward pass through its learner (2 FLOPs a
    multiply-add, 1 an activation), the action's sampling (Gumbel-max: about 4 per logit), the environment's
    Euler step (about 30 per axis), and the one-step training (forward and backward on k instances, about 3x a
    forward). A cart-pole return is the number of steps, so the steps played are the scores times the episodes."""
    from distillhub.learners.spec import LearnerSpec

    d, a, k = ds.task.obs_dim, ds.task.n_actions, ds.k
    steps = float(result.scores.sum()) * result.n_episodes
    fwd = 0.0
    for text in result.specs:
        spec = LearnerSpec.parse(text)
        widths = [d] + [spec.h] * spec.L + [a]
        fwd += sum(2 * i * o + o for i, o in pairwise(widths))
    fwd /= len(result.specs)
    dims = ds.task.env_kwargs.get("dims", 1)
    flops = {"learner forward": steps * fwd, "sampling": steps * 4 * a, "environment": steps * 30 * dims,
             "one-step training": 3 * fwd * k * len(result.specs)}
    flops["total"] = sum(flops.values())
    flops["agent steps"] = steps
    return flops


def single_cell_rows(ds, path: str, repeats: int = 3) -> list[dict]:
    """The main job's cell (lambda, 100 x 100, seed 0) under protocol v2 on 1 and 2 local workers (the same bits),
    under v1 (one chunk: one core) for comparison, and its FLOP bound at this CPU's measured matmul rates. Each
    configuration runs ``repeats`` times, interleaved with the others, after a full-size warm-up on both
    processes (a fresh process's first large tensors cost page faults); the ratios are of the medians."""
    from distillhub.executors.local import _HELPERS

    rows = []
    # the helper process starts (and imports torch) on first use and is then kept: time it warm, as a table's cells do
    # (`distillhub eval`'s default, the auto executor: this process and one helper per other free core)
    evaluate(ds, "lambda", n_learners=50, n_episodes=2, seed=0, executor=LocalExecutor(processes="auto"))
    if "pool" in _HELPERS:  # wait until the helper is up, then let both processes play full-size chunks
        _HELPERS["pool"].submit(time.sleep, 0).result()
        evaluate(ds, "lambda", n_learners=100, n_episodes=100, seed=0, executor=LocalExecutor(processes="auto"))
    configs = {"protocol v2, --workers 1": {"executor": LocalExecutor(processes=1)},
               "protocol v2, --workers 2 (this process + 1 kept helper)": {"executor": LocalExecutor(processes=2)},
               "protocol v2, auto (this process + 1 helper per other free core)": {"executor": LocalExecutor(processes="auto")},
               "protocol v1 (one chunk), auto": {"executor": LocalExecutor(processes="auto"), "protocol": "v1"}}
    times: dict[str, list[float]] = {label: [] for label in configs}
    results = {}
    for _ in range(repeats):
        for label, kwargs in configs.items():
            start = time.perf_counter()
            results[label] = evaluate(ds, "lambda", n_learners=100, n_episodes=100, seed=0, **kwargs)
            times[label].append(time.perf_counter() - start)
    cells = {label: (float(np.median(t)), results[label]) for label, t in times.items()}
    for label, t in times.items():
        rows.append({"what": f"cell 100x100 lambda, {label}", "seconds": f"{np.median(t):.2f} ({min(t):.2f}-{max(t):.2f})",
                     "mean score": round(float(results[label].scores.mean()), 1)})
    t1, r1 = cells["protocol v2, --workers 1"]
    for label in ("protocol v2, --workers 2 (this process + 1 kept helper)",
                  "protocol v2, auto (this process + 1 helper per other free core)"):
        t2, r2 = cells[label]
        same = bool((r1.scores == r2.scores).all())
        rows.append({"what": f"speed-up of {label.split(', ')[1].split(' (')[0]} over 1 (same scores bit for bit: {same})",
                     "seconds": None, "mean score": None, "ratio": round(t1 / t2, 2)})
    rows += core_scaling_rows(path)
    flops = cell_flops(ds, r2)
    small = matmul_rate((25, 100, 64, 64))
    peak = matmul_rate((1, 1024, 1024, 1024), repeats=5)
    from distillhub.executors.local import usable_cores

    cores = usable_cores()  # the auto executor's workers: this process and one helper per other free core
    for name in ("learner forward", "sampling", "environment", "one-step training", "total"):
        rows.append({"what": f"work: {name}", "seconds": None, "mean score": None, "GFLOP": round(flops[name] / 1e9, 2)})
    for label, rate in ((f"the cell's own batched matmul ([25,100,64] @ [25,64,64]), {small:.1f} GFLOP/s a core", small),
                        (f"a 1024^3 matmul, {peak:.1f} GFLOP/s a core", peak)):
        bound = flops["total"] / (rate * 1e9 * cores)
        rows.append({"what": f"FLOP bound on {cores} cores at {label}", "seconds": round(bound, 3), "mean score": None,
                     "ratio": round(t2 / bound, 1)})
    rows.append({"what": f"agent steps played: {flops['agent steps']:,.0f}", "seconds": None, "mean score": None})
    return rows


def _time_chunks(path: str, indices: tuple[int, ...], barrier, out) -> None:
    """Runs chunks ``indices`` of a 100 x 100 lambda cell in this process on one thread, after a warm-up and once
    every process of the comparison is ready (``barrier``), and puts the seconds into ``out``."""
    torch.set_num_threads(1)
    from distillhub.evaluate.core import plan_cell, run_chunk

    plan = plan_cell(load_dataset(path), "lambda", n_learners=100, n_episodes=100, seed=0)
    run_chunk(plan, 3)
    barrier.wait()
    start = time.perf_counter()
    for i in indices:
        run_chunk(plan, i)
    out.put(time.perf_counter() - start)


def _timed_processes(path: str, parts: list[tuple[int, ...]]) -> float:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier, out = ctx.Barrier(len(parts)), ctx.Queue()
    procs = [ctx.Process(target=_time_chunks, args=(path, part, barrier, out)) for part in parts]
    for proc in procs:
        proc.start()
    seconds = max(out.get() for _ in procs)
    for proc in procs:
        proc.join()
    return seconds


def core_scaling_rows(path: str) -> list[dict]:
    """What the CPU itself allows: two chunks in one process, then one chunk in each of two processes started
    together (no executor, no transfer). Two cores that shared nothing would take half the time; the ratio is
    the most any executor can get from a second core here (shared caches and memory bandwidth, and on a VM,
    vCPUs that may be one core's two hyperthreads)."""
    alone = _timed_processes(path, [(0, 1)])
    both = _timed_processes(path, [(0,), (1,)])
    return [{"what": "chunks 1 and 2 in one process, one after the other", "seconds": round(alone, 2), "mean score": None},
            {"what": "chunk 1 and chunk 2 in two processes at once (the CPU's own scaling)", "seconds": round(both, 2),
             "mean score": None, "ratio": round(alone / both, 2)}]


def table1_rows() -> list[dict]:
    """Table 1 (60 cells of 100 x 100) under protocol v1 and v2 on the local auto executor, in one run."""
    exp = load_experiment(ROOT / "eval/table1.yaml")
    rows = []
    for protocol in ("v2", "v1", "v2"):  # v2 first and last: the machine's drift shows as the two v2 times
        start = time.perf_counter()
        long, _ = run_experiment(exp, executor=LocalExecutor(processes="auto"), protocol=protocol)
        rows.append({"what": f"Table 1 (60 cells of 100x100), protocol {protocol}, auto executor",
                     "seconds": round(time.perf_counter() - start, 1), "mean score": round(float(long["mean"].mean()), 1)})
    return rows


def _spin() -> None:
    while True:
        pass


def thread_rows(ds, load: int, repeats: int) -> list[dict]:
    """The lambda cell on one thread and on the default count, with ``load`` busy processes running."""
    import multiprocessing as mp

    from distillhub.evaluate import core

    default = torch.get_num_threads()
    busy = [mp.get_context("spawn").Process(target=_spin, daemon=True) for _ in range(load)]
    for b in busy:
        b.start()
    rows = []
    try:
        time.sleep(1.0 if load else 0.0)
        for threads, label in ((1, "1 thread (the evaluator)"), (0, f"{default} threads (torch's default, before)")):
            with core.chunk_threads(threads):
                times = [evaluate(ds, "lambda", n_learners=100, n_episodes=100, seed=0).seconds for _ in range(repeats)]
            policy = os.environ.get("OMP_WAIT_POLICY", "default")
            rows.append({"what": f"cell 100x100 lambda, {label}, OMP_WAIT_POLICY {policy}, {load} busy processes",
                         "seconds": f"{min(times):.2f}-{max(times):.2f}", "mean score": None})
    finally:
        for b in busy:
            b.kill()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table1", action="store_true", help="also time the whole of Table 1")
    ap.add_argument("--load", type=int, metavar="N", help="only the thread comparison, with N busy processes")
    ap.add_argument("--repeats", type=int, default=3, help="timings per configuration with --load (default: 3)")
    ap.add_argument("--dataset", default=str(REF) if REF.exists() else "cartpole-2d-k3")
    args = ap.parse_args()
    ds = load_dataset(args.dataset)
    evaluate(ds, "lambda", n_learners=4, n_episodes=4)  # warm-up
    if args.load is not None:
        print(pd.DataFrame(thread_rows(ds, args.load, args.repeats)).to_string(index=False))
        return
    rows = single_cell_rows(ds, args.dataset)
    for dist in ["lambda", "ortho-1", "xe", "xe-1", "random-h", "random-L"]:
        r = evaluate(ds, dist, n_learners=100, n_episodes=100, seed=0)
        rows.append({"what": f"cell 100x100 {dist}, in process", "seconds": round(r.seconds, 2), "mean score": round(float(r.scores.mean()), 1)})
    per_ep = naive_episodes(ds, 10)
    rows.append({"what": "naive loop, per 100 episodes", "seconds": round(per_ep * 100, 2), "mean score": None})
    rows.append({"what": "naive loop, one 100x100 cell (extrapolated)", "seconds": round(per_ep * 10_000, 1), "mean score": None})
    if args.table1:
        rows += table1_rows()
    print(f"dataset {ds.name}, torch {torch.__version__}, {os.cpu_count()} cores; cells other than the first three "
          "in this process (chunks on one thread each)")
    print(pd.DataFrame(rows).astype(object).fillna("").to_string(index=False))


if __name__ == "__main__":
    main()
