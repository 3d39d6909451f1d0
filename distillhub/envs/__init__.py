"""The environments: batched implementations of every task's dynamics, for the evaluator and the trainers.

Importing this package imports neither torch nor an emulator (each module imports what it uses); it
registers N-D cart-pole with gymnasium as ``distillhub/NDCartPole-v0`` by name, without importing it.
"""

from __future__ import annotations

__all__ = ["ENV_ID", "register_envs"]

ENV_ID = "distillhub/NDCartPole-v0"
"""gymnasium id of N-D cart-pole (its ``dims`` keyword picks N)."""


def register_envs() -> None:
    """Register distillhub's gymnasium environments (idempotent)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="distillhub.envs.cartpole:NDCartPoleEnv", kwargs={"dims": 1})


register_envs()
