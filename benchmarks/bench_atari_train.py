"""Atari training benchmark: seconds per PPMO meta-epoch (rollout, inner step + meta-forward,
meta-backward, critic) at encoder levels 4, 3 and 0, and seconds per PPO epoch, for the
configuration before issue 10's speed-ups (float32, the separate alpha_a critic) and after
(bfloat16 autocast, the encoder critic where there is an encoder).

Each configuration runs ``--warmup`` untimed and ``--epochs`` timed (meta-)epochs with the Atari
defaults of ``distillhub distill atari`` (8 environments x 128 steps, minibatch 256, 4 policy
epochs) on one torch thread, on continuing episodes.

    python benchmarks/bench_atari_train.py [--game SpaceInvaders] [--levels 4,3,0] [--epochs 2]

Timings on a shared machine are noisy: the load average is printed with them; compare rows of one run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import pandas as pd
import torch

from distillhub.distill.ppmo import PPMORun
from distillhub.distill.ppo import PPORun
from distillhub.distill.settings import PPMOSettings, PPOSettings, family_defaults

CONFIGS = {"before": {"precision": "float32", "critic": "separate"},
           "after": {"precision": "bfloat16", "critic": "auto"}}
PHASES = ["t_rollout", "t_meta_forward", "t_meta_backward", "t_critic"]


def time_run(run, step, warmup: int, epochs: int) -> dict[str, float]:
    for _ in range(warmup):
        step()
    rows, t0 = [], time.perf_counter()
    for _ in range(epochs):
        rows.append(step())
    out = {"seconds": (time.perf_counter() - t0) / epochs}
    for phase in PHASES:
        out[phase] = sum(r.get(phase, 0.0) for r in rows) / epochs
    run.env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--game", default="SpaceInvaders")
    ap.add_argument("--levels", default="4,3,0")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--no-ppo", action="store_true", help="skip the PPO epochs")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for level in [int(v) for v in args.levels.split(",")]:
            for name, cfg in CONFIGS.items():
                s = PPMOSettings(**{**family_defaults(PPMOSettings, "atari"), "family": "atari", "game": args.game,
                                    "encoder_level": level, **cfg})
                run = PPMORun(s, tmp)
                res = time_run(run, run.meta_epoch, args.warmup, args.epochs)
                label = "PPMO full" if level == 0 else f"PPMO l={level}"
                rows.append({"run": label, "config": name, **cfg, **res})
                print(rows[-1], flush=True)
        if not args.no_ppo:
            for name, cfg in CONFIGS.items():
                s = PPOSettings(**{**family_defaults(PPOSettings, "atari"), "family": "atari", "game": args.game,
                                   "precision": cfg["precision"]})
                run = PPORun(s, tmp)
                res = time_run(run, run.epoch_step, args.warmup, args.epochs)
                rows.append({"run": "PPO", "config": name, "precision": cfg["precision"], "critic": "separate", **res})
                print(rows[-1], flush=True)
    df = pd.DataFrame(rows).fillna(0.0)
    print(f"\n{args.game}, 8 envs x 128 steps a (meta-)epoch, 1 torch thread; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores\n")
    print(df.to_markdown(index=False, floatfmt=".2f"))
    for run_name in df["run"].unique():
        sub = df[df["run"] == run_name].set_index("config")["seconds"]
        if {"before", "after"} <= set(sub.index):
            print(f"{run_name}: {sub['before']:.2f} s -> {sub['after']:.2f} s per epoch ({sub['before'] / sub['after']:.1f}x)")


if __name__ == "__main__":
    main()
