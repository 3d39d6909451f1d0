"""The evaluator's batches of episodes: one episode per slot, none restarted until the next ``reset``.

:class:`EpisodeBatch` is what every batch shares (the :class:`distillhub.envs.protocols.BatchedEnv` contract:
shape, device, ``done`` and step counters, and the defaults of an env that cannot permute its episodes
and has no emulator parts). Its kinds: ``BatchedNDCartPole``, pure torch physics that can permute its
episodes; ``BatchedAtari``, emulators in parts that step on their own; and :class:`VectorEpisodes`, one
gymnasium-style vector env (``BatchedMuJoCo``, the gym family's batches).

The emulators auto-reset; these batches ignore that: once a slot's episode ends it stays ``done`` and
earns nothing, so the evaluator accounts for each episode exactly once even when episodes end at
different times. ``max_steps`` truncates every episode.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from distillhub.errors import DistillhubError

if TYPE_CHECKING:
    from distillhub.envs.protocols import EnvPart, StepResult

__all__ = ["EpisodeBatch", "VectorEpisodes", "uniform_box_sampler"]


class EpisodeBatch(ABC):
    """``batch_shape`` episodes, one per slot, advanced together (see :class:`distillhub.envs.protocols.BatchedEnv`).

    Subclasses implement :meth:`reset`, :meth:`step` and :meth:`observation`; one that can permute its
    episodes sets ``supports_reorder = True`` and implements :meth:`reorder`, one whose emulators step in
    groups on their own sets ``parts`` (and is a :class:`distillhub.envs.protocols.PipelinedEnv`), one that holds
    emulators releases them in :meth:`close`.
    """

    supports_reorder: bool = False
    parts: Sequence[EnvPart] = ()

    def __init__(self, batch_shape: tuple[int, ...] | int, *, device: torch.device | str = "cpu",
                 max_steps: int | None = None) -> None:
        self.batch_shape = (batch_shape,) if isinstance(batch_shape, int) else tuple(batch_shape)
        self.n_envs = int(np.prod(self.batch_shape))
        self.device = torch.device(device)
        self.max_steps = max_steps
        self.done = torch.ones(self.batch_shape, dtype=torch.bool, device=self.device)
        self.steps = torch.zeros(self.batch_shape, dtype=torch.long, device=self.device)

    @abstractmethod
    def reset(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Start every slot's episode; the observations."""

    @abstractmethod
    def step(self, actions: torch.Tensor) -> StepResult:
        """Returns ``(obs, reward, terminated, truncated)``; finished slots get reward 0."""

    @abstractmethod
    def observation(self) -> torch.Tensor:
        """The latest observations, ``[*batch_shape, *obs]``."""

    def reorder(self, index: torch.Tensor) -> None:
        """Permute the episodes along the last batch axis; only where ``supports_reorder``."""
        raise NotImplementedError(f"{type(self).__name__} cannot permute its episodes (supports_reorder is False)")

    def close(self) -> None:
        """Release the emulators; nothing to do here."""


class VectorEpisodes(EpisodeBatch):
    """One episode per slot over a gymnasium-style vector env: subclasses set ``self.env`` and implement
    ``_to_obs`` and ``_to_actions``. Emulators cannot be permuted, so the rollout never compacts them."""

    env: Any

    def __init__(self, batch_shape: tuple[int, ...] | int, *, device: torch.device | str = "cpu",
                 max_steps: int | None = None) -> None:
        super().__init__(batch_shape, device=device, max_steps=max_steps)
        self._obs: torch.Tensor | None = None

    def _to_obs(self, raw) -> torch.Tensor:
        raise NotImplementedError

    def _to_actions(self, actions: torch.Tensor) -> np.ndarray:
        raise NotImplementedError

    def _env_step(self, actions: np.ndarray, running: torch.Tensor):
        """``self.env.step(actions)``; ``running`` (the slots still playing) lets a subclass skip the others."""
        return self.env.step(actions)

    def observation(self) -> torch.Tensor:
        if self._obs is None:
            raise RuntimeError(f"{type(self).__name__}.observation() before reset()")
        return self._obs

    def reset(self, generator: torch.Generator | None = None) -> torch.Tensor:
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator)) if generator is not None else None
        raw, _ = self.env.reset(seed=seed)
        self.done.zero_()
        self.steps.zero_()
        self._obs = self._to_obs(raw)
        return self._obs

    def _tensor(self, value, dtype=None) -> torch.Tensor:
        return torch.as_tensor(np.asarray(value, dtype=dtype)).to(self.device).reshape(self.batch_shape)

    def step(self, actions: torch.Tensor):
        """Returns ``(obs, reward, terminated, truncated)``; finished slots get reward 0."""
        running = ~self.done
        raw, reward, term, trunc, _ = self._env_step(self._to_actions(actions), running)
        reward = self._tensor(reward, np.float32)
        term = self._tensor(term, bool) & running
        self.steps = self.steps + running.long()
        cap = self.steps >= self.max_steps if self.max_steps else torch.zeros_like(term)
        trunc = (self._tensor(trunc, bool) | cap) & running & ~term
        self.done = self.done | term | trunc
        self._obs = self._to_obs(raw)
        return self._obs, torch.where(running, reward, 0.0), term, trunc

    def close(self) -> None:
        self.env.close()


def uniform_box_sampler(env_id: str, device):
    """Actions uniform in a gymnasium ``Box`` action space's bounds (the random agent of continuous control)."""
    import warnings

    import gymnasium as gym
    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        space = gym.make(env_id).action_space
    if not isinstance(space, gym.spaces.Box):
        raise DistillhubError(f"`{env_id}` has a {type(space).__name__} action space; continuous control needs a Box")
    low, high = (torch.as_tensor(b, dtype=torch.float32, device=device) for b in (space.low, space.high))
    return lambda z, g: low + (high - low) * torch.rand(z.shape, generator=g, device=z.device)
