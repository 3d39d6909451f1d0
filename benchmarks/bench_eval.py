"""Evaluator benchmark: one 100 x 100 cell per distribution on 2-D cart-pole, the whole of Table 1,
and a naive per-episode loop (one gymnasium env, one learner, step by step) for scale.

    python benchmarks/bench_eval.py            # cells + naive loop
    python benchmarks/bench_eval.py --table1   # also the full Table 1 (10 datasets x 6 distributions)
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
from pathlib import Path

import gymnasium as gym
import pandas as pd
import torch

import distillhub.envs  # noqa: F401  (registers the environment)
from distillhub.evaluate.core import evaluate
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
    rows = []
    for dist in ["lambda", "ortho-1", "xe", "xe-1", "random-h", "random-L"]:
        r = evaluate(ds, dist, n_learners=100, n_episodes=100, seed=0)
        rows.append({"what": f"cell 100x100 {dist}", "seconds": round(r.seconds, 2), "mean score": round(float(r.scores.mean()), 1)})
    per_ep = naive_episodes(ds, 10)
    rows.append({"what": "naive loop, per 100 episodes", "seconds": round(per_ep * 100, 2), "mean score": None})
    rows.append({"what": "naive loop, one 100x100 cell (extrapolated)", "seconds": round(per_ep * 10_000, 1), "mean score": None})
    if args.table1:
        exp = load_experiment(ROOT / "eval/table1.yaml")
        start = time.perf_counter()
        long, _ = run_experiment(exp)
        rows.append({"what": "Table 1 (60 cells of 100x100)", "seconds": round(time.perf_counter() - start, 1),
                     "mean score": round(float(long["mean"].mean()), 1)})
    print(f"dataset {ds.name}, torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(pd.DataFrame(rows).to_string(index=False))


if __name__ == "__main__":
    main()
