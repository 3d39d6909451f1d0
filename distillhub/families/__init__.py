"""The task families distillhub ships (``cartpole``, ``atari``, ``mujoco``, ``gym``) and the base class of
a family. The registry that finds them lives beside the task type, in :mod:`distillhub.tasks`; the names
are re-exported here for plug-in authors."""

from __future__ import annotations

from distillhub.families.base import TaskFamily
from distillhub.tasks import ENTRY_POINT_GROUP, families, get_family, register_family

__all__ = ["ENTRY_POINT_GROUP", "TaskFamily", "families", "get_family", "register_family"]
