"""What one action held for a whole episode scores in an Atari game: a reference for a distilled
dataset's score (is it playing, or has its policy found one good button?).

Every action of the game's minimal set is played constantly in ``--episodes`` episodes (the paper's
preprocessing through ale-py's vector env, up to 30 random no-ops at reset, seeded), beside the uniform
random agent, and the table prints the mean, min and max return of each.

    python benchmarks/atari_constant_actions.py [--game Centipede] [--episodes 8]

Centipede (8 episodes): RIGHTFIRE 11,676, DOWNRIGHTFIRE 10,292, DOWNFIRE 9,412, against the random
agent's 2,443 (Table 1's random-agent row), so a Centipede score in the thousands needs no more than a
policy that fires while it moves right. Space Invaders: FIRE 285 (every episode alike), the random agent 166.

The table also gives what training with ``--reward-clip 1`` sees: the clipped return (every scoring event
counts 1) and both per agent step. In Centipede (2 episodes) the clipped rate ranks UPFIRE (0.102) and FIRE
(0.093) above DOWNFIRE (0.089) and RIGHTFIRE (0.070), while the score rate ranks DOWNFIRE first (8.4 a step,
FIRE 5.8): clipping points PPO at the wrong button, which is why ``--reward-clip 0 --reward-scale 0.01``
exists.
"""

from __future__ import annotations

import argparse
import time

import pandas as pd
import torch

from distillhub.envs.atari import BatchedAtari


def action_meanings(game: str) -> list[str]:
    import ale_py
    import gymnasium as gym

    gym.register_envs(ale_py)
    env = gym.make(f"ALE/{game}-v5")
    try:
        return list(env.unwrapped.get_action_meanings())
    finally:
        env.close()


def constant_action_returns(game: str, episodes: int, *, seed: int = 0,
                            max_steps: int = 27_000) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``[A, episodes]`` game scores, clipped returns (each reward clipped to [-1, 1]) and agent steps, row
    ``a`` holding action ``a`` for the whole episode."""
    probe = BatchedAtari(game, (1, 1), max_steps=1)
    n_actions = probe.n_actions
    probe.close()
    env = BatchedAtari(game, (n_actions, episodes), max_steps=max_steps)
    try:
        env.reset(torch.Generator().manual_seed(seed))
        actions = torch.arange(n_actions).view(-1, 1).expand(n_actions, episodes)
        total = torch.zeros(n_actions, episodes)
        clipped = torch.zeros(n_actions, episodes)
        steps = torch.zeros(n_actions, episodes)
        while not bool(env.done.all()):
            alive = ~env.done
            _, reward, _, _ = env.step(actions)
            total += reward
            clipped += reward.clamp(-1.0, 1.0)
            steps += alive.float()
        return total, clipped, steps
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--game", default="Centipede")
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    returns, clipped, steps = constant_action_returns(args.game, args.episodes, seed=args.seed)
    names = action_meanings(args.game)
    table = pd.DataFrame({"action": range(len(returns)), "meaning": names[: len(returns)],
                          "mean": returns.mean(1).numpy(), "min": returns.min(1).values.numpy(),
                          "max": returns.max(1).values.numpy(), "clipped": clipped.mean(1).numpy(),
                          "steps": steps.mean(1).numpy(), "score/step": (returns.sum(1) / steps.sum(1)).numpy(),
                          "clipped/step": (clipped.sum(1) / steps.sum(1)).numpy()}).sort_values("mean", ascending=False)
    print(f"{args.game}: each action held for a whole episode, {args.episodes} episodes each "
          f"(seed {args.seed}, {time.perf_counter() - t0:.0f} s)\n")
    print(table.to_markdown(index=False, floatfmt=("", "", ".1f", ".1f", ".1f", ".1f", ".0f", ".2f", ".3f")))


if __name__ == "__main__":
    main()
