"""Atari benchmark (Centipede): initialise + train 16 alpha_a learners one step together, and
agent-steps per second while the 16 play (one episode each, batched, actions sampled).

The play is timed on the dataset's own pipeline (the published Centipede file records `gymnasium`,
the authors' preprocessing, which the evaluator honours) and on `ale-vector` (the C++ vector env,
`distillhub eval --pipeline ale-vector`), unpipelined (``env.step``: the CNN of all 16, then all
emulators) and, on ale-vector, pipelined (``run_episodes``: the CNN of one half of the learners
runs while the other half's emulators step), each with the learners playing in float32 and in
bfloat16 (``--precision bfloat16``).

    python benchmarks/bench_atari.py [--steps 400] [--repeats 2] [--dataset rl2sl/centipede-k10]

Needs the published Centipede file: mirrored at ../shared/reference/rl-to-sl-2025, or cached by
`distillhub pull centipede-k10`. The plays are timed without the no-op resets (timed on their own,
with creating the emulators; about 1 to 2 s for 16). Timings on a shared machine are noisy: the load average is printed next to them.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import pandas as pd
import torch

from distillhub.envs.atari import BatchedAtari
from distillhub.evaluate.core import _atari_batch, cell_seeds
from distillhub.evaluate.rollout import run_episodes, sample_actions
from distillhub.learners.distributions import get_distribution
from distillhub.registry import load_dataset

REF = Path(__file__).resolve().parents[2] / "shared/reference/rl-to-sl-2025"


def play_plain(trained, env, generator: torch.Generator, steps: int) -> tuple[torch.Tensor, float]:
    """The unpipelined loop: every step the CNN of all learners, then all emulators. Returns the
    returns and the seconds the no-op resets took."""
    t0 = time.perf_counter()
    obs = env.reset(generator)
    reset_s = time.perf_counter() - t0
    returns = torch.zeros(env.batch_shape)
    for _ in range(steps):
        obs, reward, _, _ = env.step(sample_actions(trained.forward(obs), generator))
        returns += reward
    return returns, reset_s


def time_resets(env) -> list[float]:
    """Make ``env.reset`` add the seconds it takes to the returned one-element list."""
    spent, reset = [0.0], env.reset

    def timed(generator=None):
        t0 = time.perf_counter()
        out = reset(generator)
        spent[0] += time.perf_counter() - t0
        return out

    env.reset = timed
    return spent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="rl2sl/centipede-k10")
    ap.add_argument("--learners", type=int, default=16)
    ap.add_argument("--steps", type=int, default=400, help="agent steps per learner in the play benchmark")
    ap.add_argument("--repeats", type=int, default=2, help="timed plays of each kind")
    args = ap.parse_args()
    load_start = os.getloadavg()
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

    game = ds.task.env_id.removesuffix("NoFrameskip-v4")
    own = ds.task.env_kwargs.get("pipeline", "ale-vector")
    plays = [(own, "unpipelined")] + [("ale-vector", "unpipelined")] * (own != "ale-vector") + [("ale-vector", "pipelined")]
    kinds = [(pipeline, how, precision) for precision in ("float32", "bfloat16") for pipeline, how in plays]
    rates: dict[tuple[str, str, str], list[float]] = {kind: [] for kind in kinds}
    returns: dict[tuple[str, str, str], torch.Tensor] = {}
    learners = {"float32": trained, "bfloat16": trained.cast(torch.bfloat16)}
    seed = cell_seeds(0)[1]
    with torch.no_grad():
        for rep in range(args.repeats):
            for (pipeline, how, precision), rate in rates.items():
                play = learners[precision]
                g_ep = torch.Generator().manual_seed(seed)
                t0 = time.perf_counter()
                env = BatchedAtari(game, (n, 1), max_steps=args.steps, pipeline=pipeline)
                t1 = time.perf_counter()
                if how == "pipelined":  # run_episodes resets: time the reset inside it, to leave it out as below
                    spent = time_resets(env)
                    ret = run_episodes(play.forward, env, g_ep, policy_rows=play.forward_rows)
                    reset_s = spent[0]
                else:
                    ret, reset_s = play_plain(play, env, g_ep, args.steps)
                t2 = time.perf_counter()
                agent_steps = int(env.steps.sum())
                env.close()
                returns.setdefault((pipeline, how, precision), ret)
                rate.append(agent_steps / (t2 - t1 - reset_s))
                load = os.getloadavg()[0]
                rows.append({"what": f"create {n} emulators + no-op resets, {pipeline} {how} {precision} (rep {rep})",
                             "seconds": t1 - t0 + reset_s, "per learner": None})
                rows.append({"what": f"play {n} x {args.steps} agent steps, {pipeline} "
                                     f"{how} {precision} (rep {rep}, load {load:.2f})", "seconds": t2 - t1 - reset_s,
                             "per learner": None})
    df = pd.DataFrame(rows)
    loads = [" ".join(f"{v:.2f}" for v in lo) for lo in (load_start, os.getloadavg())]
    print(f"{ds.name}; {platform.processor() or platform.machine()}, {os.cpu_count()} cores; torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads (the pipelined play uses 1, and the emulators' threads); "
          f"load average (1, 5, 15 min) at start {loads[0]}, at end {loads[1]}")
    print(df.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    for precision in learners:
        same = torch.equal(returns["ale-vector", "unpipelined", precision], returns["ale-vector", "pipelined", precision])
        print(f"per-learner returns on ale-vector, {precision}, unpipelined vs pipelined: {'identical' if same else 'DIFFERENT'}")
    print(f"\nagent-steps per second while {n} learners play ({n} x {args.steps} steps, best of {args.repeats}):")
    table = pd.DataFrame([{"pipeline": p, "loop": h, "precision": q, "best": round(max(r)), "all": ", ".join(f"{v:.0f}" for v in r)}
                          for (p, h, q), r in rates.items()])
    print(table.to_string(index=False))


if __name__ == "__main__":
    main()
