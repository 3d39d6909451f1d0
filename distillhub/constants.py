"""Every environment variable distillhub reads, named in one place (as ``huggingface_hub.constants``), and
the installed package's version. The values are read when they are used, not at import, so a variable set
after ``import distillhub`` still counts."""

from __future__ import annotations

import os

__all__ = ["CACHE", "DEBUG", "DOWNLOAD_TIMEOUT", "HF_ENDPOINT", "INDEX", "MEMORY_LIMIT", "MIRROR", "MUJOCO_BACKEND",
           "OFFLINE", "RAY_ADDRESS", "XDG_CACHE_HOME", "env", "env_flag", "version"]

CACHE = "DISTILLHUB_CACHE"
"""Folder of pulled datasets (default: ``$XDG_CACHE_HOME/distillhub`` or ``~/.cache/distillhub``)."""
XDG_CACHE_HOME = "XDG_CACHE_HOME"
INDEX = "DISTILLHUB_INDEX"
"""Folder of dataset cards that replaces the packaged index."""
MIRROR = "DISTILLHUB_MIRROR"
"""Folder holding the paper authors' files (an air-gapped mirror of their upstream URLs)."""
OFFLINE = ("HF_HUB_OFFLINE", "DISTILLHUB_OFFLINE")
"""Either set to 1/true/yes/on: no network; pulls resolve from the cache and the mirror only."""
DOWNLOAD_TIMEOUT = "DISTILLHUB_DOWNLOAD_TIMEOUT"
HF_ENDPOINT = "HF_ENDPOINT"
MEMORY_LIMIT = "DISTILLHUB_MEMORY_LIMIT"
"""The evaluator's memory limit (``--memory-limit``), e.g. ``8G``."""
MUJOCO_BACKEND = "DISTILLHUB_MUJOCO_BACKEND"
"""The batched MuJoCo stepper: ``auto``, ``mjbatch`` or ``gymnasium``."""
RAY_ADDRESS = "RAY_ADDRESS"
DEBUG = "DISTILLHUB_DEBUG"
"""Set: the CLI prints the traceback of an error instead of its one line."""

_TRUE = ("1", "true", "yes", "on")


def env(name: str) -> str | None:
    """The variable's value, or None where it is unset or empty."""
    return os.environ.get(name) or None


def env_flag(*names: str) -> bool:
    """Whether any of ``names`` is set to 1, true, yes or on (any case)."""
    return any(os.environ.get(n, "").strip().lower() in _TRUE for n in names)


def version() -> str:
    """The installed distillhub's version (its package metadata); ``0+unknown`` from a tree not installed."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _version

    try:
        return _version("distillhub")
    except PackageNotFoundError:
        return "0+unknown"
