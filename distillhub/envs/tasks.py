"""Task descriptions: what a dataset is for, as data that a card stores and reads back."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from distillhub.errors import InvalidDatasetError, UnknownNameError
from distillhub.families import families, first, get_family
from distillhub.families.atari import ATARI_ACTIONS, ATARI_PREPROCESSING, atari_task
from distillhub.families.cartpole import cartpole_task
from distillhub.families.mujoco import MUJOCO_SIZES, MUJOCO_V4, MUJOCO_V5, mujoco_task

if TYPE_CHECKING:
    from distillhub.families.base import TaskFamily

__all__ = [
    "ATARI_ACTIONS",
    "ATARI_PREPROCESSING",
    "MUJOCO_SIZES",
    "MUJOCO_V4",
    "MUJOCO_V5",
    "Task",
    "atari_task",
    "cartpole_task",
    "mujoco_task",
    "parse_task",
    "task_for_env",
    "task_from_dict",
]

@dataclass(frozen=True)
class Task:
    """An environment plus the exact input space the learner sees.

    ``name`` is the short registry name (``cartpole-2d``); ``env_id`` and ``env_kwargs`` make it with
    ``gymnasium.make``; ``obs_shape`` and ``n_actions`` are the learner's input and output sizes;
    ``family`` names the :class:`~distillhub.families.TaskFamily` that knows how to run it (``task.impl``).
    """

    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    obs_shape: tuple[int, ...] = ()
    action_space: str = "discrete"
    n_actions: int = 0
    preprocessing: str = "none"
    max_return: float | None = None
    family: str = ""

    def __post_init__(self) -> None:
        if not self.family:
            raise InvalidDatasetError(f"task {self.name}: name its family (cartpole, atari, mujoco, gym, ...)",
                                      field="task.family")

    @property
    def k_min(self) -> int:
        """Fewest instances that can separate the actions: ceil(c / 2) + 1 (1 for continuous actions)."""
        return math.ceil(self.n_actions / 2) + 1 if self.action_space == "discrete" else 1

    @property
    def obs_dim(self) -> int:
        return math.prod(self.obs_shape)

    @property
    def impl(self) -> TaskFamily:
        """The task's family: what builds its environments, learners and critic."""
        return get_family(self.family)

    @property
    def label(self) -> str:
        """How messages name the environment: its gymnasium id (``Hopper-v4``, whose version decides the
        observation), or for N-D cart-pole, whose id needs ``dims``, the short name (``cartpole-2d``)."""
        return self.impl.label(self)

    def batched_env(self, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int | None = None, norm=None):
        """A batched implementation of this task's environment (one episode per slot)."""
        return self.impl.eval_env(self, batch_shape, device=device, max_steps=max_steps, norm=norm)

    def to_dict(self) -> dict[str, Any]:
        space = {"type": self.action_space, "n": self.n_actions} if self.action_space == "discrete" else {
            "type": self.action_space, "shape": [self.n_actions]}
        return {
            "name": self.name,
            "family": self.family,
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "preprocessing": self.preprocessing,
            "observation_shape": list(self.obs_shape),
            "action_space": space,
        }


def parse_task(name: str) -> Task:
    """Resolve a short task name such as ``cartpole-3d``, ``pong``, ``hopper-v5`` or ``acrobot``."""
    task = first("task_for_name", name)
    if task is None:
        raise UnknownNameError("task", name, [n for fam in families() for n in fam.known_names()])
    return task


def task_for_env(env_id: str) -> Task:
    """The task of a gymnasium id (``Hopper-v4``, ``PongNoFrameskip-v4``, ``Acrobot-v1``) or short task name
    (``hopper-v5``, ``cartpole-2d``). N-D cart-pole's id needs its ``dims``, so it takes the short name."""
    task = first("task_for_env", env_id)
    if task is not None:
        return task
    try:
        return parse_task(env_id)
    except UnknownNameError:
        known = [i for fam in families() for i in fam.known_env_ids()]
        raise UnknownNameError("environment", env_id, known + get_family("cartpole").known_names()) from None


def task_from_dict(d: dict[str, Any]) -> Task:
    """Rebuild a task from a card's ``task`` mapping and check it is self-consistent. The family is the
    card's ``task.family`` where it has one (cards written before families were data have none: then
    the family that recognises ``env_id`` claims it)."""
    if not isinstance(d, dict):
        raise InvalidDatasetError("card field `task` must be a mapping", field="task")
    named = d.get("family")
    if named is not None:
        if not isinstance(named, str):
            raise InvalidDatasetError(f"card field `task.family` must be a family name, got {named!r}", field="task.family")
        task = get_family(named).task_from_card(d)
    else:
        task = first("task_from_card", d)
    if task is None:
        raise InvalidDatasetError(f"card field `task.env_id`: unsupported environment {d.get('env_id')!r}",
                                  field="task.env_id")
    shape = d.get("observation_shape")
    if shape is not None and tuple(shape) != task.obs_shape:
        raise InvalidDatasetError(
            f"card field `task.observation_shape` is {list(shape)} but {task.label} observes {list(task.obs_shape)}",
            field="task.observation_shape",
        )
    space = d.get("action_space") or {}
    n = space.get("n", (space.get("shape") or [None])[0])
    if n is not None and n != task.n_actions:
        raise InvalidDatasetError(
            f"card field `task.action_space.n` is {n} but {task.label} has {task.n_actions} actions",
            field="task.action_space.n",
        )
    return task
