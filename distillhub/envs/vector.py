"""One episode per slot over a gymnasium-style vector env (Atari, MuJoCo).

The emulators auto-reset; these batches ignore that: once a slot's episode ends it stays
``done`` and earns nothing, so the evaluator accounts for each episode exactly once even
when episodes end at different times. ``max_steps`` truncates every episode.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["VectorEpisodes"]


class VectorEpisodes:
    """Base class: subclasses set ``self.env`` and implement ``_to_obs`` and ``_to_actions``."""

    supports_reorder = False  # emulators cannot be permuted, so the rollout never compacts them

    def __init__(self, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int | None = None) -> None:
        self.batch_shape = (batch_shape,) if isinstance(batch_shape, int) else tuple(batch_shape)
        self.n_envs = int(np.prod(self.batch_shape))
        self.device = torch.device(device)
        self.max_steps = max_steps
        self.done = torch.ones(self.batch_shape, dtype=torch.bool, device=self.device)
        self.steps = torch.zeros(self.batch_shape, dtype=torch.long, device=self.device)
        self._obs: torch.Tensor | None = None

    def _to_obs(self, raw) -> torch.Tensor:
        raise NotImplementedError

    def _to_actions(self, actions: torch.Tensor) -> np.ndarray:
        raise NotImplementedError

    def observation(self) -> torch.Tensor:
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
        raw, reward, term, trunc, _ = self.env.step(self._to_actions(actions))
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
