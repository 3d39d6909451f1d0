"""What PPMO and the PPO baseline share: the critic, rollouts, GAE, the clipped policy loss."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from torch import nn

from distillhub.evaluate.rollout import sample_actions

if TYPE_CHECKING:
    from distillhub.envs.protocols import TrainEnv

__all__ = ["DIAGNOSTICS", "EpisodeTracker", "Rollout", "clipped_surrogate", "collect_rollout", "gae", "mean_of", "ppo_epochs",
           "to_cpu"]


class EpisodeTracker:
    """Running returns of the rollout environments and the last ``window`` finished episodes."""

    def __init__(self, n_envs: int, window: int = 20) -> None:
        self.running = torch.zeros(n_envs)
        self.finished: deque[float] = deque(maxlen=window)
        self.total = 0

    def update(self, reward: torch.Tensor, done: torch.Tensor) -> None:
        self.running += reward
        for r in self.running[done].tolist():
            self.finished.append(r)
            self.total += 1
        self.running[done] = 0.0

    @property
    def mean(self) -> float:
        return sum(self.finished) / len(self.finished) if self.finished else float("nan")

    def state(self) -> dict:
        return {"running": self.running.clone(), "finished": list(self.finished), "total": self.total}

    def load(self, state: dict) -> None:
        self.running = state["running"].clone()
        self.finished = deque(state["finished"], maxlen=self.finished.maxlen)
        self.total = state["total"]


@dataclass
class Rollout:
    obs: torch.Tensor  # [T, E, *obs]
    actions: torch.Tensor  # [T, E] (discrete) or [T, E, A] (continuous, unclipped samples)
    logprobs: torch.Tensor  # [T, E]
    advantages: torch.Tensor  # [T, E]
    returns: torch.Tensor  # [T, E]

    def flat(self) -> Rollout:
        t, e = self.logprobs.shape
        return Rollout(self.obs.reshape(t * e, *self.obs.shape[2:]), self.actions.reshape(t * e, *self.actions.shape[2:]),
                       self.logprobs.reshape(-1), self.advantages.reshape(-1), self.returns.reshape(-1))

    def to(self, device: str | torch.device) -> Rollout:
        """The rollout on ``device`` (the same tensors where they are there already)."""
        return Rollout(self.obs.to(device), self.actions.to(device), self.logprobs.to(device),
                       self.advantages.to(device), self.returns.to(device))


def mean_of(values: list[torch.Tensor]) -> float:
    """The mean of scalar tensors as Python floats added in order, as ``total += float(v)`` would add them, with
    one device-to-host copy for them all (a per-update ``float()`` waits for a GPU every minibatch)."""
    total = 0.0
    for v in torch.stack(values).tolist():
        total += v
    return total / len(values)


def to_cpu(out):
    """A network's output (a tensor, or a tuple of them such as a Gaussian's mean and log-std) on the CPU."""
    return tuple(o.cpu() for o in out) if isinstance(out, tuple) else out.cpu()


def check_reward_settings(reward_clip: float, reward_scale: float) -> None:
    """Refuse a reward transform that would train on nothing or on noise: the scale must be a positive finite
    number and the clip a non-negative one (0: no clip)."""

    from distillhub.errors import DistillhubError

    if not (math.isfinite(reward_scale) and reward_scale > 0):
        raise DistillhubError(f"--reward-scale must be a positive number (1: the game's rewards), got {reward_scale}")
    if not (math.isfinite(reward_clip) and reward_clip >= 0):
        raise DistillhubError(f"--reward-clip must be 0 (no clip) or a positive bound, got {reward_clip}")


@torch.no_grad()
def collect_rollout(
    policy: Callable[[torch.Tensor], torch.Tensor],
    critic: nn.Module,
    env: TrainEnv,
    obs: torch.Tensor,
    n_steps: int,
    generator: torch.Generator,
    tracker: EpisodeTracker,
    *,
    gamma: float,
    gae_lambda: float,
    sample: Callable | None = None,
    policy_value: Callable | None = None,
    reward_clip: float = 0.0,
    reward_scale: float = 1.0,
    device: str | torch.device = "cpu",
) -> tuple[Rollout, torch.Tensor]:
    """Run ``n_steps`` in the auto-resetting batched ``env`` (a :class:`~distillhub.envs.protocols.TrainEnv`) from
    ``obs``; return the rollout (with GAE advantages) and the observation to continue from.

    ``sample(out, generator) -> (action, logp)`` turns the policy's output into actions
    (default: categorical over logits). A truncated episode (step or return cap reached)
    bootstraps from the critic's value of its final observation; a terminated one does not.
    ``reward_clip > 0`` trains on rewards clipped to ``[-reward_clip, reward_clip]``, after multiplying them by
    ``reward_scale`` (the tracker still counts the raw game score). ``policy_value(obs) -> (out, value [E, 1])``, where given, replaces ``policy`` and ``critic`` at
    each step (a policy and critic that share an encoder run it once).

    The networks run on ``device``; ``env``, ``obs``, the rollout and the sampling stay on the CPU: each
    step's observations go to the device and the outputs come back before actions are drawn, so the
    actions are drawn from the CPU ``generator`` in the same order on every device.
    """
    e = obs.shape[0]
    obs_buf = torch.empty(n_steps, *obs.shape)
    act_buf: torch.Tensor | None = None
    logp_buf = torch.empty(n_steps, e)
    rew_buf = torch.empty(n_steps, e)
    done_buf = torch.empty(n_steps, e)
    val_buf = torch.empty(n_steps, e)
    boot_buf = torch.zeros(n_steps, e)
    for t in range(n_steps):
        x = obs.to(device)
        if policy_value is not None:
            out, value = policy_value(x)
        else:
            out, value = policy(x), critic(x)
        out, value = to_cpu(out), value.cpu()
        if sample is None:
            action = sample_actions(out, generator)
            logp = torch.log_softmax(out, -1).gather(-1, action[:, None]).squeeze(-1)
        else:
            action, logp = sample(out, generator)
        if act_buf is None:
            act_buf = torch.empty(n_steps, *action.shape, dtype=action.dtype)
        obs_buf[t], act_buf[t], logp_buf[t] = obs, action, logp
        val_buf[t] = value.squeeze(-1)
        next_obs, reward, terminated, truncated = env.step(action)
        done = terminated | truncated
        if truncated.any():
            boot_buf[t] = torch.where(truncated, critic(next_obs.to(device)).squeeze(-1).cpu(), 0.0)
        trained = reward * reward_scale if reward_scale != 1.0 else reward
        rew_buf[t] = trained.clamp(-reward_clip, reward_clip) if reward_clip else trained
        done_buf[t] = done.float()
        tracker.update(reward, done)
        obs = env.reset_done(done, generator)
    if act_buf is None:
        raise ValueError(f"a rollout needs at least one step, got n_steps = {n_steps}")
    next_value = critic(obs.to(device)).squeeze(-1).cpu()
    adv, ret = gae(rew_buf, val_buf, done_buf, boot_buf, next_value, gamma=gamma, gae_lambda=gae_lambda)
    return Rollout(obs_buf, act_buf, logp_buf, adv, ret), obs


def gae(rewards, values, dones, bootstrap, next_value, *, gamma: float, gae_lambda: float):
    """Generalised advantage estimation; ``dones[t]`` is whether the step *from* t ended the episode."""
    n_steps = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(n_steps)):
        nonterminal = 1.0 - dones[t]
        nv = next_value if t == n_steps - 1 else values[t + 1]
        delta = rewards[t] + gamma * (nv * nonterminal + bootstrap[t]) - values[t]
        last = delta + gamma * gae_lambda * nonterminal * last
        adv[t] = last
    return adv, adv + values


DIAGNOSTICS = ("pg_loss", "v_loss", "entropy", "approx_kl", "clipfrac")
"""What every PPO update records, as CleanRL logs them: the clipped policy loss, the value loss, the policy's
entropy, the approximate KL divergence ``mean((r - 1) - log r)`` and the fraction of ratios clipped."""


def clipped_surrogate(logp, old_logp, advantages, entropy, *, clip: float, ent_coef: float):
    """The clipped surrogate of any policy family from its log-probabilities and entropy, with the minibatch's
    advantages normalised. Inputs ``[B]`` (one policy: a scalar loss) or ``[P, B]`` (``P`` policies trained side
    by side: each row its own loss and statistics, ``[P]``); ``entropy`` is the minibatch mean, ``[]`` or ``[P]``."""
    rows = advantages.dim() > 1
    if rows:
        adv = (advantages - advantages.mean(-1, keepdim=True)) / (advantages.std(-1, keepdim=True) + 1e-8)
    else:
        adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip))
    pg = surrogate.mean(-1) if rows else surrogate.mean()
    with torch.no_grad():
        kl, clipped = (ratio - 1) - log_ratio, ((ratio - 1).abs() > clip).float()
        approx_kl, clipfrac = (kl.mean(-1), clipped.mean(-1)) if rows else (kl.mean(), clipped.mean())
    loss = pg - ent_coef * entropy
    return loss, {"pg_loss": pg.detach(), "entropy": entropy.detach(), "approx_kl": approx_kl, "clipfrac": clipfrac}


def ppo_epochs(n: int, *, policy_epochs: int, minibatch: int, permutation: Callable[[], torch.Tensor],
               update: Callable[[torch.Tensor], dict[str, torch.Tensor]]) -> dict[str, float]:
    """PPO's update loop, the one PPMO, PPO and the fidelity studies' batched PPO share: ``policy_epochs``
    passes over a rollout of ``n`` samples, each in minibatches of ``minibatch`` indices cut from a fresh
    ``permutation()`` (``[n]``, or ``[P, n]`` for ``P`` policies: the minibatch is cut along the last axis).
    ``update(indices)`` takes one gradient step and returns its :data:`DIAGNOSTICS` as scalar tensors; the
    result is each one's mean over every minibatch, read from the device once at the end."""
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in DIAGNOSTICS}
    for _ in range(policy_epochs):
        perm = permutation()
        for lo in range(0, n, minibatch):
            stats = update(perm[..., lo : lo + minibatch])
            for key in DIAGNOSTICS:
                parts[key].append(stats[key].detach())
    return {k: mean_of(v) for k, v in parts.items()}
