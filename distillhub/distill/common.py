"""What PPMO and the PPO baseline share: the critic, rollouts, GAE, the clipped policy loss."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING

import torch
from torch import nn

from distillhub.evaluate.rollout import sample_actions

if TYPE_CHECKING:
    from distillhub.protocols import TrainEnv

__all__ = ["EpisodeTracker", "Rollout", "autocast", "clipped_surrogate", "collect_rollout", "gae", "mean_of",
           "mlp_critic", "resolve_precision", "to_cpu"]


def autocast(precision: str, device: str | torch.device = "cpu"):
    """The forward passes' compute dtype as a context: ``torch.autocast`` for ``bfloat16`` (matmuls and
    convolutions in bfloat16, reductions and losses in float32), nothing for ``float32``. The names are
    the evaluator's ``--precision`` choices, or ``auto`` (:func:`resolve_precision`)."""
    import contextlib

    from distillhub.errors import DistillhubError
    from distillhub.evaluate.core import PRECISIONS

    precision = resolve_precision(precision, device)
    if precision not in PRECISIONS:
        raise DistillhubError(f"--precision must be one of {', '.join(PRECISIONS)} or auto, got `{precision}`")
    dtype = PRECISIONS[precision]
    if dtype == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=dtype)


def fast_bfloat16(device: str | torch.device = "cpu") -> bool:
    """Whether ``device`` runs bfloat16 convolutions and matmuls natively: a CUDA device that supports
    bfloat16, or a CPU with AMX or AVX512-BF16. Elsewhere torch emulates them, and bfloat16 is slower than
    float32 (Atari's level-4 training step: about 1.5x on an AVX512 Xeon without either)."""
    dev = torch.device(device)
    if dev.type == "cuda":
        return torch.cuda.is_bf16_supported()
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()
                or getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> str:
    """``--precision auto``: bfloat16 where ``device`` computes it natively (:func:`fast_bfloat16`), else
    float32. Any other name is returned as it is (:func:`autocast` checks it)."""
    if precision != "auto":
        return precision
    return "bfloat16" if fast_bfloat16(device) else "float32"


def mlp_critic(obs_dim: int, generator: torch.Generator, *, h: int = 64, L: int = 2) -> nn.Sequential:
    """The alpha_c-shaped value network: tanh MLP, orthogonal init, output gain 1.0."""
    widths = [obs_dim] + [h] * L + [1]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(pairwise(widths)):
        lin = nn.Linear(a, b)
        last = i == len(widths) - 2
        with torch.no_grad():
            nn.init.orthogonal_(lin.weight, gain=1.0 if last else math.sqrt(2), generator=generator)
            lin.bias.zero_()
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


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
    import math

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
    """Run ``n_steps`` in the auto-resetting batched ``env`` (a :class:`~distillhub.protocols.TrainEnv`) from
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


def clipped_surrogate(logp, old_logp, advantages, entropy, *, clip: float, ent_coef: float):
    """The clipped surrogate of any policy family from its log-probabilities and entropy."""
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    log_ratio = logp - old_logp
    ratio = log_ratio.exp()
    pg = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip)).mean()
    with torch.no_grad():
        approx_kl = ((ratio - 1) - log_ratio).mean()
        clipfrac = ((ratio - 1).abs() > clip).float().mean()
    loss = pg - ent_coef * entropy
    return loss, {"pg_loss": pg.detach(), "entropy": entropy.detach(), "approx_kl": approx_kl, "clipfrac": clipfrac}
