"""Task families and their registry.

distillhub ships four families: ``cartpole`` (N-D cart-pole), ``atari`` (the paper's ALE games),
``mujoco`` (gymnasium's MuJoCo tasks) and ``gym`` (any registered gymnasium environment with a
``Box`` observation and a ``Discrete`` or ``Box`` action space). Another package adds one by
subclassing :class:`TaskFamily` and declaring an entry point in the ``distillhub.families`` group::

    [project.entry-points."distillhub.families"]
    minatar = "my_package.minatar:MinAtarFamily"

or, at run time, with :func:`register_family`. Lookups by task name, environment id or card try
the built-in families first, then the others in the order they registered.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

from distillhub.errors import DistillhubError
from distillhub.families.base import TaskFamily

if TYPE_CHECKING:
    from distillhub.envs.tasks import Task

__all__ = ["ENTRY_POINT_GROUP", "TaskFamily", "families", "get_family", "register_family"]

ENTRY_POINT_GROUP = "distillhub.families"
_BUILTIN = {
    "cartpole": "distillhub.families.cartpole:CartPoleFamily",
    "atari": "distillhub.families.atari:AtariFamily",
    "mujoco": "distillhub.families.mujoco:MuJoCoFamily",
    "gym": "distillhub.families.gym:GymFamily",  # last: it claims any gymnasium id the others do not
}
_REGISTRY: dict[str, TaskFamily] = {}
_loaded = False


def register_family(family: TaskFamily | type[TaskFamily], *, replace: bool = False) -> TaskFamily:
    """Add ``family`` (an instance or a class) to the registry; a second family of the same name is refused
    unless ``replace``."""
    fam = family() if isinstance(family, type) else family
    if not isinstance(fam, TaskFamily):
        raise TypeError(f"a task family must subclass distillhub.families.TaskFamily, got {type(fam).__name__}")
    if fam.name in _REGISTRY and not replace and type(_REGISTRY[fam.name]) is not type(fam):
        raise DistillhubError(f"a task family named `{fam.name}` is already registered "
                              f"({type(_REGISTRY[fam.name]).__module__}); pick another name")
    _REGISTRY[fam.name] = fam
    return fam


def _load(target: str) -> Any:
    import importlib

    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _ensure_loaded() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for target in _BUILTIN.values():
        register_family(_load(target))
    from importlib.metadata import entry_points

    builtin = _BUILTIN.keys()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in builtin:
            continue
        try:
            register_family(ep.load())
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break distillhub
            warnings.warn(f"distillhub: task family `{ep.name}` from {ep.value} failed to load: {exc}", stacklevel=2)


def families() -> list[TaskFamily]:
    """Every registered family, built-in ones first, the generic gymnasium family last."""
    _ensure_loaded()
    order = [n for n in _BUILTIN if n != "gym"] + [n for n in _REGISTRY if n not in _BUILTIN] + ["gym"]
    return [_REGISTRY[n] for n in order if n in _REGISTRY]


def get_family(name: str) -> TaskFamily:
    """The family called ``name`` (one line listing the known ones if there is none)."""
    _ensure_loaded()
    if name not in _REGISTRY:
        from distillhub.errors import UnknownNameError

        raise UnknownNameError("task family", name, list(_REGISTRY))
    return _REGISTRY[name]


def first(method: str, *args) -> Task | None:
    """The first family's non-None answer to ``method(*args)``."""
    for fam in families():
        task = getattr(fam, method)(*args)
        if task is not None:
            return task
    return None
