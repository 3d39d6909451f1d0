"""Random architecture search scored through a distilled dataset.

Samples architectures (depth, width, activation), trains each one SGD step on the dataset,
scores it in the real environment, and prints the ranking. Every candidate costs one gradient
step and a few batched episodes, so the whole search takes seconds.

    python examples/nas_random_search.py --dataset cartpole-2d-k3 --candidates 24 --episodes 20
"""

from __future__ import annotations

import argparse
import random

import torch
from torch import nn

import distillhub as dh


def build(in_dim: int, out_dim: int, depth: int, width: int, act: str, rng: torch.Generator) -> nn.Module:
    layers: list[nn.Module] = []
    d = in_dim
    for _ in range(depth):
        lin = nn.Linear(d, width)
        nn.init.orthogonal_(lin.weight, gain=2**0.5, generator=rng)
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.Tanh() if act == "tanh" else nn.ReLU()]
        d = width
    out = nn.Linear(d, out_dim)
    nn.init.orthogonal_(out.weight, gain=0.01, generator=rng)
    nn.init.zeros_(out.bias)
    return nn.Sequential(*layers, out)


def positive(text: str) -> int:
    value = int(text) if text.strip().lstrip("+").isdigit() else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="cartpole-2d-k3")
    ap.add_argument("--candidates", type=positive, default=24)
    ap.add_argument("--episodes", type=positive, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    ds = dh.load(args.dataset)
    py_rng, rng = random.Random(args.seed), torch.Generator().manual_seed(args.seed)
    archs = [(py_rng.randint(1, 4), py_rng.choice([16, 32, 64, 128, 256]), py_rng.choice(["tanh", "relu"]))
             for _ in range(args.candidates)]
    models = [build(ds.task.obs_dim, ds.task.n_actions, L, h, act, rng) for L, h, act in archs]
    trained = dh.train(models, ds)
    names = [f"L={L} h={h} {act}" for L, h, act in archs]
    # dh.score warms the environment up first, so `seconds` is each model's own (the first is not charged for
    # the imports and the first environment)
    table = dh.score(trained, ds, episodes=args.episodes, seed=args.seed, names=names)
    table = table.sort_values("mean", ascending=False).reset_index(drop=True)
    print(f"{len(models)} architectures trained one step on {ds.name} and scored over {args.episodes} episodes each:")
    print(table[["model", "mean", "std", "seconds"]].to_string())


if __name__ == "__main__":
    main()
