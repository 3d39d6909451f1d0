"""Learners: specs, distributions and batched stacks.

The names are bound on first use (PEP 562), so importing a light submodule (``learners.spec``,
``learners.protocols``, ``learners.cost``) does not import torch through this package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from distillhub.learners.distributions import (
        DISTRIBUTIONS,
        Distribution,
        get_distribution,
        grid_distributions,
        parse_arch_grid,
    )
    from distillhub.learners.spec import LearnerSpec
    from distillhub.learners.stack import LearnerBatch, MLPStack, mlp_forward, sgd_step

_LAZY = {
    "DISTRIBUTIONS": "distributions",
    "Distribution": "distributions",
    "get_distribution": "distributions",
    "grid_distributions": "distributions",
    "parse_arch_grid": "distributions",
    "LearnerSpec": "spec",
    "LearnerBatch": "stack",
    "MLPStack": "stack",
    "mlp_forward": "stack",
    "sgd_step": "stack",
}

__all__ = ["DISTRIBUTIONS", "Distribution", "LearnerBatch", "LearnerSpec", "MLPStack", "get_distribution",
           "grid_distributions", "mlp_forward", "parse_arch_grid", "sgd_step"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"distillhub.learners.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
