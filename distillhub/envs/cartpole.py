"""N-D cart-pole: N independent classic cart-poles driven by one discrete action (docs/protocol.md#environments).

Two implementations of the same dynamics:

* :class:`NDCartPoleEnv`, a gymnasium environment registered as ``distillhub/NDCartPole-v0``;
* :class:`BatchedNDCartPole`, many episodes in one float64 tensor, for the evaluator and PPMO.

Both integrate with explicit Euler exactly as gymnasium's ``CartPole-v1`` does, in float64, and
return float32 observations laid out axis-major ``[x_1, x_dot_1, theta_1, theta_dot_1, x_2, ...]``.
Action ``a`` pushes axis ``a // 2`` with ``+F`` when ``a`` is odd and ``-F`` when even; the other
axes get no force. Reward is +1 per step (the failing step included); an episode terminates when
any axis fails and is truncated when its return reaches ``max_steps`` (500).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

from distillhub.envs import ENV_ID
from distillhub.envs.vector import EpisodeBatch

__all__ = ["ENV_ID", "BatchedNDCartPole", "CartPolePhysics", "NDCartPoleEnv"]


@dataclass(frozen=True)
class CartPolePhysics:
    """The constants of gymnasium's CartPole, shared by both implementations."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5  # half the pole's length
    force_mag: float = 10.0
    tau: float = 0.02
    x_threshold: float = 2.4
    theta_threshold_radians: float = 12 * 2 * math.pi / 360
    max_steps: int = 500

    @property
    def total_mass(self) -> float:
        return self.masspole + self.masscart

    @property
    def polemass_length(self) -> float:
        return self.masspole * self.length


PHYSICS = CartPolePhysics()


def _euler_step(x, x_dot, theta, theta_dot, force, cos, sin, p: CartPolePhysics = PHYSICS):
    """One explicit Euler step, written once for numpy scalars/arrays and torch tensors alike."""
    costheta = cos(theta)
    sintheta = sin(theta)
    # the grouping (x * x) mirrors gymnasium's np.square(x), so float64 results agree to the last bit
    temp = (force + p.polemass_length * (theta_dot * theta_dot) * sintheta) / p.total_mass
    thetaacc = (p.gravity * sintheta - costheta * temp) / (
        p.length * (4.0 / 3.0 - p.masspole * (costheta * costheta) / p.total_mass)
    )
    xacc = temp - p.polemass_length * thetaacc * costheta / p.total_mass
    return (
        x + p.tau * x_dot,
        x_dot + p.tau * xacc,
        theta + p.tau * theta_dot,
        theta_dot + p.tau * thetaacc,
    )


def _forces(action, dims: int, p: CartPolePhysics = PHYSICS) -> np.ndarray:
    force = np.zeros(dims, dtype=np.float64)
    force[action // 2] = p.force_mag if action % 2 == 1 else -p.force_mag
    return force


class NDCartPoleEnv(gym.Env):
    """Gymnasium N-D cart-pole. ``dims=1`` has exactly the dynamics of ``CartPole-v1``.

    The 500-step limit is part of the environment (``truncated`` is set when the return reaches
    ``max_steps``), so the environment behaves the same with or without a ``TimeLimit`` wrapper.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium.Env declares it an instance attribute, not a ClassVar

    def __init__(self, dims: int = 1, max_steps: int = PHYSICS.max_steps) -> None:
        if not isinstance(dims, (int, np.integer)) or dims < 1:
            raise ValueError(f"dims must be a positive integer, got {dims!r}")
        self.dims = int(dims)
        self.max_steps = int(max_steps)
        high_axis = np.array(
            [PHYSICS.x_threshold * 2, np.inf, PHYSICS.theta_threshold_radians * 2, np.inf],
            dtype=np.float32,
        )
        high = np.tile(high_axis, self.dims)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(2 * self.dims)
        self.state: np.ndarray | None = None
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(low=-0.05, high=0.05, size=(4 * self.dims,))
        self._steps = 0
        return self.state.astype(np.float32), {}

    def step(self, action):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        action = int(action)
        if not 0 <= action < 2 * self.dims:
            raise ValueError(f"action {action} is outside Discrete({2 * self.dims})")
        s = self.state.reshape(self.dims, 4)
        force = _forces(action, self.dims)
        x, x_dot, theta, theta_dot = _euler_step(s[:, 0], s[:, 1], s[:, 2], s[:, 3], force, np.cos, np.sin)
        self.state = np.stack([x, x_dot, theta, theta_dot], axis=1).reshape(-1)
        self._steps += 1
        terminated = bool(
            np.any(np.abs(x) > PHYSICS.x_threshold)
            or np.any(np.abs(theta) > PHYSICS.theta_threshold_radians)
        )
        truncated = not terminated and self._steps >= self.max_steps
        return self.state.astype(np.float32), 1.0, terminated, truncated, {}


class BatchedNDCartPole(EpisodeBatch):
    """``batch_shape`` independent N-D cart-pole episodes advanced together in float64 torch tensors.

    Episodes never auto-reset: once done, an episode keeps its final state, earns no more reward
    and reports ``done`` until :meth:`reset` (or :meth:`reset_done`) starts it again. Pure torch, so the
    episodes can be permuted (:meth:`reorder`) and there is nothing to close.
    """

    supports_reorder = True
    max_steps: int

    def __init__(
        self,
        dims: int,
        batch_shape: tuple[int, ...] | int,
        *,
        device: torch.device | str = "cpu",
        max_steps: int = PHYSICS.max_steps,
    ) -> None:
        super().__init__(batch_shape, device=device, max_steps=max_steps)
        self.dims = int(dims)
        self.n_actions = 2 * self.dims
        self.obs_dim = 4 * self.dims
        self.state = torch.zeros(*self.batch_shape, self.dims, 4, dtype=torch.float64, device=self.device)
        # force per action: [2N, N]
        table = torch.zeros(self.n_actions, self.dims, dtype=torch.float64)
        for a in range(self.n_actions):
            table[a, a // 2] = PHYSICS.force_mag if a % 2 == 1 else -PHYSICS.force_mag
        self._force_table = table.to(self.device)

    def observation(self) -> torch.Tensor:
        return self.state.reshape(*self.batch_shape, self.obs_dim).to(torch.float32)

    def reset(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Start every episode afresh, each state variable uniform in [-0.05, 0.05]."""
        return self.reset_done(torch.ones_like(self.done), generator)

    def reset_done(self, mask: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """Restart the episodes where ``mask`` is true; return the observation of all episodes."""
        fresh = torch.rand(self.state.shape, generator=generator, dtype=torch.float64, device=self.device)
        fresh = fresh * 0.1 - 0.05
        m = mask[..., None, None]
        self.state = torch.where(m, fresh, self.state)
        self.steps = torch.where(mask, 0, self.steps)
        self.done = self.done & ~mask
        return self.observation()

    def set_state(self, state: torch.Tensor) -> None:
        """Set the state from observation-shaped float64 values (used to mirror another env)."""
        self.state = state.to(torch.float64).reshape(*self.batch_shape, self.dims, 4).clone()
        self.steps.zero_()
        self.done.zero_()

    def reorder(self, index: torch.Tensor) -> None:
        """Permute episodes along the last batch axis (``index`` has ``batch_shape``)."""
        self.state = self.state.gather(-3, index[..., None, None].expand_as(self.state))
        self.steps = self.steps.gather(-1, index)
        self.done = self.done.gather(-1, index)

    def step(self, actions: torch.Tensor):
        """Advance every running episode by ``actions`` (long, ``batch_shape``).

        Returns ``(obs, reward, terminated, truncated)``; reward is 1 for episodes that were
        running before this step and 0 for those already done.
        """
        running = ~self.done
        force = self._force_table[actions]
        s = self.state
        x, x_dot, theta, theta_dot = _euler_step(
            s[..., 0], s[..., 1], s[..., 2], s[..., 3], force, torch.cos, torch.sin
        )
        new = torch.stack([x, x_dot, theta, theta_dot], dim=-1)
        self.state = torch.where(running[..., None, None], new, s)
        self.steps = self.steps + running.long()
        failed = (x.abs() > PHYSICS.x_threshold).any(-1) | (theta.abs() > PHYSICS.theta_threshold_radians).any(-1)
        terminated = running & failed
        truncated = running & ~failed & (self.steps >= self.max_steps)
        self.done = self.done | terminated | truncated
        return self.observation(), running.to(torch.float32), terminated, truncated
