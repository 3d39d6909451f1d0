"""The evaluator: batched rollouts, statistics, and the paper's tables.

``dh.evaluate(ds, ...)`` calls this package (:func:`distillhub.api.evaluate_df`; see
``distillhub.CallablePackage``). Its names are imported on first use, so that
``distillhub.evaluate.options`` (what the CLI needs to parse ``eval``) imports no torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__all__ = ["CellResult", "EvalOptions", "evaluate", "evaluate_random", "score_policies"]

_LAZY = {"CellResult": "core", "evaluate": "core", "evaluate_random": "core", "score_policies": "core",
         "EvalOptions": "options"}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)


if TYPE_CHECKING:
    from distillhub.evaluate.core import CellResult, evaluate, evaluate_random, score_policies
    from distillhub.evaluate.options import EvalOptions
