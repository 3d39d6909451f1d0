"""Batched rollouts: ``n`` policies x ``m`` episodes in one tensor, actions sampled."""

from __future__ import annotations

from collections.abc import Callable

import torch

__all__ = ["sample_actions", "run_episodes"]


def sample_actions(logits: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Sample from softmax(logits) along the last axis (Gumbel-max, one uniform per logit)."""
    u = torch.rand(logits.shape, generator=generator, device=logits.device, dtype=logits.dtype)
    return torch.argmax(logits - torch.log(-torch.log(u)), dim=-1)


def run_episodes(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env,
    generator: torch.Generator,
    *,
    on_step: Callable[[int, int], None] | None = None,
    compact_every: int = 25,
    sample: Callable[[torch.Tensor, torch.Generator], torch.Tensor] = sample_actions,
) -> torch.Tensor:
    """Run one episode in every slot of ``env`` (batch shape ``[n, m]``) and return the returns.

    ``policy`` maps observations ``[n, m, *obs]`` to logits ``[n, m, A]`` (row ``i`` is policy
    ``i``), which ``sample`` turns into actions (categorical by default). Episodes that finished keep earning nothing; the loop ends when all are done.
    Every ``compact_every`` steps the episodes of each row are reordered so the running ones
    come first (a learner's score is the mean over its episodes, so order is irrelevant) and the
    forward pass only sees the running columns. ``on_step(t, running)`` reports progress.
    """
    if not getattr(env, "supports_reorder", True):
        compact_every = 0
    obs = env.reset(generator)
    n, m = env.batch_shape
    returns = torch.zeros(n, m, device=env.device)
    width = m  # columns [0, width) may still be running in some row
    t = 0
    while True:
        if compact_every and t and t % compact_every == 0:
            order = torch.argsort(env.done.to(torch.int8), dim=1, stable=True)
            env.reorder(order)
            returns = returns.gather(1, order)
            width = int((~env.done).sum(1).max())
            obs = env.observation()
            if width == 0:
                break
        elif not t and env.done.all():
            break
        logits = policy(obs[:, :width])
        actions = sample(logits, generator)
        if width < m:
            actions = torch.cat([actions, actions.new_zeros(n, m - width)], dim=1)
        obs, reward, _, _ = env.step(actions)
        returns += reward
        t += 1
        running = int((~env.done).sum())
        if on_step is not None:
            on_step(t, running)
        if running == 0:
            break
    return returns
