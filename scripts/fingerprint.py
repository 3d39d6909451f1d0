"""Fingerprints of what the evaluator and the trainers compute, to show a refactor changed no number.

For every bundled and published dataset (``DISTILLHUB_MIRROR`` for the authors' files) it scores a
small cell (lambda, and on cart-pole two more distributions), the random agent of each task, and a
few meta-epochs of PPMO and PPO per family, and prints one sha256 per item of the exact float64
scores / float32 tensors. Run it before and after a change and diff the outputs:

    python scripts/fingerprint.py > before.txt   # on the old commit
    python scripts/fingerprint.py > after.txt    # on the new one
    diff before.txt after.txt                    # nothing: bit for bit the same
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = a.detach().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a)
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def cells(quick: bool) -> None:
    from distillhub.api import load
    from distillhub.evaluate.core import evaluate, evaluate_random
    from distillhub.registry.index import load_index

    names = sorted(load_index())
    tasks = {}
    for name in names:
        try:
            ds = load(name)
        except Exception as exc:  # noqa: BLE001 - an authors' file not in the mirror: report it and go on
            print(f"{name:42s} unavailable ({type(exc).__name__})")
            continue
        fam = ds.task.env_id
        steps = 60 if "NoFrameskip" in fam else (100 if ds.task.action_space == "continuous" else None)
        dists = ["lambda"] + (["xe", "random-h"] if ds.task.name.startswith("cartpole") and not quick else [])
        for dist in dists:
            norm = {"obs_norm": "warmup", "warmup_steps": 100} if (ds.task.action_space == "continuous"
                                                                  and "obs_mean" not in ds.extras) else {}
            r = evaluate(ds, dist, n_learners=3, n_episodes=2, seed=0, max_steps=steps, **norm)
            print(f"{name:42s} {dist:9s} {digest(r.scores)} {np.nanmean(r.scores):.4f}")
        tasks.setdefault(ds.task.env_id + str(ds.task.env_kwargs), (ds.task, steps))
    for key, (task, steps) in sorted(tasks.items()):
        r = evaluate_random(task, n_agents=3, n_episodes=2, seed=0, max_steps=steps)
        print(f"random {task.label:35s} {digest(r.scores)} {np.nanmean(r.scores):.4f}")


def runs() -> None:
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPMOSettings, PPOSettings

    cases = [
        ("ppmo cartpole-2d", PPMORun, PPMOSettings(family="cartpole", dims=2, k=3, meta_epochs=3, n_envs=4, n_steps=32,
                                                   minibatch=64, eval_every=0, final_learners=2, final_episodes=1)),
        ("ppmo reacher", PPMORun, PPMOSettings(family="mujoco", env="Reacher-v4", k=8, meta_epochs=2, n_envs=2,
                                               n_steps=32, minibatch=32, eval_every=0, final_learners=2,
                                               final_episodes=1)),
        ("ppmo pong l4", PPMORun, PPMOSettings(family="atari", game="Pong", k=4, meta_epochs=2, n_envs=2, n_steps=16,
                                               minibatch=16, eval_every=0, final_learners=2, final_episodes=1,
                                               encoder_level=4, eval_max_steps=50, precision="float32")),
        ("ppo cartpole-2d", PPORun, PPOSettings(family="cartpole", dims=2, epochs=2, n_envs=4, n_steps=32, minibatch=64,
                                                eval_every=0, eval_learners=2, eval_episodes=1)),
    ]
    for label, cls, s in cases:
        with tempfile.TemporaryDirectory() as tmp:
            run = cls(s, Path(tmp) / "run")
            run.run(resume=False, progress=False)
            tensors = run.data.tensors() if hasattr(run, "data") else {k: p for k, p in enumerate(run.params)}
            print(f"{label:42s} {digest(*tensors.values())}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="lambda only")
    p.add_argument("--no-runs", action="store_true", help="skip the PPMO/PPO runs")
    a = p.parse_args()
    torch.set_num_threads(1)
    cells(a.quick)
    if not a.no_runs:
        runs()
    return 0


if __name__ == "__main__":
    sys.exit(main())
