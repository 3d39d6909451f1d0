"""Task descriptions: what a dataset is for, as data that a card stores and reads back."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

from distillhub.envs.cartpole import ENV_ID, BatchedNDCartPole
from distillhub.errors import InvalidDatasetError, UnknownNameError

__all__ = ["Task", "cartpole_task", "task_from_dict", "parse_task"]


@dataclass(frozen=True)
class Task:
    """An environment plus the exact input space the learner sees.

    ``name`` is the short registry name (``cartpole-2d``); ``env_id`` and ``env_kwargs`` make it with
    ``gymnasium.make``; ``obs_shape`` and ``n_actions`` are the learner's input and output sizes.
    """

    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    obs_shape: tuple[int, ...] = ()
    action_space: str = "discrete"
    n_actions: int = 0
    preprocessing: str = "none"
    max_return: float | None = None

    @property
    def k_min(self) -> int:
        """Fewest instances that can separate the actions: ceil(c / 2) + 1."""
        return math.ceil(self.n_actions / 2) + 1

    @property
    def obs_dim(self) -> int:
        return math.prod(self.obs_shape)

    def batched_env(self, batch_shape: tuple[int, ...] | int, *, device="cpu"):
        """A batched torch implementation of this task's environment."""
        if self.env_id == ENV_ID:
            return BatchedNDCartPole(self.env_kwargs["dims"], batch_shape, device=device)
        raise NotImplementedError(f"no batched implementation of {self.env_id} yet")

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "preprocessing": self.preprocessing,
            "observation_shape": list(self.obs_shape),
            "action_space": {"type": self.action_space, "n": self.n_actions},
        }


def cartpole_task(dims: int) -> Task:
    if not isinstance(dims, int) or dims < 1:
        raise InvalidDatasetError(f"cart-pole dims must be a positive integer, got {dims!r}", field="task.env_kwargs.dims")
    return Task(
        name=f"cartpole-{dims}d",
        env_id=ENV_ID,
        env_kwargs={"dims": dims},
        obs_shape=(4 * dims,),
        n_actions=2 * dims,
        max_return=500.0,
    )


_CARTPOLE_RE = re.compile(r"^cartpole-(\d+)d$")


def parse_task(name: str) -> Task:
    """Resolve a short task name such as ``cartpole-3d``."""
    m = _CARTPOLE_RE.match(name)
    if m and int(m.group(1)) >= 1:
        return cartpole_task(int(m.group(1)))
    raise UnknownNameError("task", name, ["cartpole-1d", "cartpole-2d", "cartpole-3d", "cartpole-4d", "cartpole-5d"])


def task_from_dict(d: dict[str, Any]) -> Task:
    """Rebuild a task from a card's ``task`` mapping and check it is self-consistent."""
    if not isinstance(d, dict):
        raise InvalidDatasetError("card field `task` must be a mapping", field="task")
    env_id = d.get("env_id")
    if env_id == ENV_ID:
        kwargs = d.get("env_kwargs") or {}
        task = cartpole_task(kwargs.get("dims"))
    else:
        raise InvalidDatasetError(f"card field `task.env_id`: unsupported environment {env_id!r}", field="task.env_id")
    shape = d.get("observation_shape")
    if shape is not None and tuple(shape) != task.obs_shape:
        raise InvalidDatasetError(
            f"card field `task.observation_shape` is {list(shape)} but {task.name} observes {list(task.obs_shape)}",
            field="task.observation_shape",
        )
    n = (d.get("action_space") or {}).get("n")
    if n is not None and n != task.n_actions:
        raise InvalidDatasetError(
            f"card field `task.action_space.n` is {n} but {task.name} has {task.n_actions} actions",
            field="task.action_space.n",
        )
    return task
