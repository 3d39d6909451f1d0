"""The evaluator: batched rollouts, statistics, and the paper's tables."""

from distillhub.evaluate.core import CellResult, evaluate, evaluate_random, score_policies

__all__ = ["CellResult", "evaluate", "evaluate_random", "score_policies"]
