"""Atari benchmark (Centipede): initialise + train 16 alpha_a learners one step together, and
agent-steps per second while the 16 play (one episode each, batched, actions sampled).

    python benchmarks/bench_atari.py [--steps 400] [--dataset rl2sl/centipede-k10]

Needs the published Centipede file: mirrored at ../shared/reference/rl-to-sl-2025, or cached by
`distillhub pull centipede-k10`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd
import torch

from distillhub.evaluate.core import _atari_batch, cell_seeds
from distillhub.learners.distributions import get_distribution
from distillhub.registry import load_dataset

REF = Path(__file__).resolve().parents[2] / "shared/reference/rl-to-sl-2025"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="rl2sl/centipede-k10")
    ap.add_argument("--learners", type=int, default=16)
    ap.add_argument("--steps", type=int, default=400, help="agent steps per learner in the play benchmark")
    args = ap.parse_args()
    ds = load_dataset(args.dataset, mirror=REF if REF.is_dir() else None)
    n = args.learners
    specs = get_distribution("lambda").sample(n, torch.Generator())
    _atari_batch(ds, specs[:1], torch.Generator().manual_seed(0), "cpu")  # warm-up

    rows = []
    for rep in range(3):
        g = torch.Generator().manual_seed(rep)
        t0 = time.perf_counter()
        batch = _atari_batch(ds, specs, g, "cpu")
        t1 = time.perf_counter()
        trained = ds.train(batch)
        t2 = time.perf_counter()
        rows.append({"what": f"init {n} learners (rep {rep})", "seconds": t1 - t0, "per learner": (t1 - t0) / n})
        rows.append({"what": f"train {n} learners one step (rep {rep})", "seconds": t2 - t1, "per learner": (t2 - t1) / n})
        rows.append({"what": f"init + train (rep {rep})", "seconds": t2 - t0, "per learner": (t2 - t0) / n})
    from distillhub.evaluate.rollout import sample_actions

    g_ep = torch.Generator().manual_seed(cell_seeds(0)[1])
    t0 = time.perf_counter()
    env = ds.task.batched_env((n, 1), max_steps=args.steps + 1)
    obs = env.reset(g_ep)
    t1 = time.perf_counter()
    with torch.no_grad():
        for _ in range(args.steps):
            obs, _, _, _ = env.step(sample_actions(trained.forward(obs), g_ep))
    t2 = time.perf_counter()
    env.close()
    rows.append({"what": f"create {n} emulators + no-op resets", "seconds": t1 - t0, "per learner": None})
    rows.append({"what": f"play {n} x {args.steps} agent steps", "seconds": t2 - t1, "per learner": None})
    df = pd.DataFrame(rows)
    print(f"{ds.name}, torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print(f"agent-steps per second while {n} learners play: {n * args.steps / (t2 - t1):.0f}")


if __name__ == "__main__":
    main()
