"""Tasks: the environments a dataset is distilled for, and their batched implementations."""

from __future__ import annotations

import gymnasium as gym

from distillhub.envs.cartpole import ENV_ID, BatchedNDCartPole, NDCartPoleEnv
from distillhub.envs.tasks import Task, cartpole_task, task_from_dict

__all__ = ["ENV_ID", "BatchedNDCartPole", "NDCartPoleEnv", "Task", "cartpole_task", "task_from_dict", "register_envs"]


def register_envs() -> None:
    """Register distillhub's gymnasium environments (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="distillhub.envs.cartpole:NDCartPoleEnv", kwargs={"dims": 1})


register_envs()
