"""Learners: specs, distributions and batched stacks."""

from distillhub.learners.distributions import (
    DISTRIBUTIONS,
    Distribution,
    get_distribution,
    grid_distributions,
    parse_arch_grid,
)
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import LearnerBatch, MLPStack, mlp_forward, sgd_step

__all__ = [
    "DISTRIBUTIONS",
    "Distribution",
    "LearnerBatch",
    "LearnerSpec",
    "MLPStack",
    "get_distribution",
    "grid_distributions",
    "mlp_forward",
    "parse_arch_grid",
    "sgd_step",
]
