"""MuJoCo tasks, batched through gymnasium's vector API (or, for the ``-v4`` environments that
:mod:`distillhub.envs.mjbatch` reproduces bit for bit, ``mj_step`` without gymnasium's wrappers), with
observation normalisation.

Observations are normalised as ``clip((obs - mean) / sqrt(var + 1e-8), -10, 10)``. The statistics
are either *frozen* (a dataset's ``obs_mean``/``obs_var``) or *running* (updated from every batch of
observations, as gymnasium's ``NormalizeObservation`` does during training).
"""

from __future__ import annotations

import numpy as np
import torch

from distillhub.envs.norm import CLIP, EPS, RunningNorm
from distillhub.envs.vector import VectorEpisodes
from distillhub.errors import DistillhubError

__all__ = ["CLIP", "EPS", "BatchedMuJoCo", "RunningNorm"]

class BatchedMuJoCo(VectorEpisodes):
    """``batch_shape`` MuJoCo episodes stepped together through gymnasium's vector API; actions are
    clipped to the action bounds and observations normalised by ``norm``.

    ``backend`` (:func:`distillhub.envs.mjbatch.choose_backend`; default the ``DISTILLHUB_MUJOCO_BACKEND``
    variable, else ``auto``): where :class:`~distillhub.envs.mjbatch.MjVectorEnv` reproduces the environment it
    replaces ``gym.make_vec``, with the same observations, rewards and ends. It also stops stepping a finished
    slot while ``norm`` is a frozen :class:`RunningNorm`: nothing then reads what that slot's emulator would
    do next (a running or watched normaliser does read it, so those keep every emulator going, as gymnasium).
    """

    def __init__(self, env_id: str, batch_shape: tuple[int, ...] | int, *, norm: RunningNorm, device="cpu",
                 max_steps: int | None = None, backend: str | None = None) -> None:
        try:
            import gymnasium as gym
            import mujoco  # noqa: F401
        except ImportError:
            raise DistillhubError('MuJoCo needs the mujoco package: pip install "distillhub[mujoco]"') from None
        from distillhub.envs.mjbatch import MjVectorEnv, choose_backend

        super().__init__(batch_shape, device=device, max_steps=max_steps)
        import warnings

        self.backend = choose_backend(env_id, backend)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if self.backend == "mjbatch":
                self.env = MjVectorEnv(env_id, self.n_envs)
            else:
                self.env = gym.make_vec(env_id, num_envs=self.n_envs, vectorization_mode="sync")
        self.low = torch.as_tensor(self.env.single_action_space.low, dtype=torch.float32)
        self.high = torch.as_tensor(self.env.single_action_space.high, dtype=torch.float32)
        self.norm = norm

    def _to_obs(self, raw: np.ndarray) -> torch.Tensor:
        return self.norm(torch.as_tensor(raw)).reshape(*self.batch_shape, -1).to(self.device)

    def _to_actions(self, actions: torch.Tensor) -> np.ndarray:
        a = actions.reshape(self.n_envs, -1).cpu().float()
        return torch.maximum(torch.minimum(a, self.high), self.low).numpy()

    def _env_step(self, actions: np.ndarray, running: torch.Tensor):
        if self.backend == "mjbatch" and type(self.norm) is RunningNorm and self.norm.frozen:
            return self.env.step(actions, active=running.reshape(-1).cpu().numpy())
        return self.env.step(actions)
