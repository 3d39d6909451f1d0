"""Tasks: the environments a dataset is distilled for, and their batched implementations.

Importing this package imports neither torch nor an emulator; the environment classes load on first use.
"""

from __future__ import annotations

from typing import Any

from distillhub.envs.tasks import Task, cartpole_task, task_from_dict
from distillhub.families.cartpole import ENV_ID

__all__ = ["ENV_ID", "BatchedNDCartPole", "NDCartPoleEnv", "Task", "cartpole_task", "register_envs", "task_from_dict"]


def register_envs() -> None:
    """Register distillhub's gymnasium environments (idempotent)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="distillhub.envs.cartpole:NDCartPoleEnv", kwargs={"dims": 1})


def __getattr__(name: str) -> Any:
    if name in ("BatchedNDCartPole", "NDCartPoleEnv"):
        from distillhub.envs import cartpole

        return getattr(cartpole, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_envs()
