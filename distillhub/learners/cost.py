"""The size of a learner by arithmetic, without building it: what the memory estimates use (a spec may ask for
``h = 10**9``, which must be refused before anything is allocated)."""

from __future__ import annotations

import math

__all__ = ["CNN_ACTIVATIONS", "cnn_params", "mlp_params"]

CNN_ACTIVATIONS = 32 * 20 * 20 + 64 * 9 * 9 + 64 * 7 * 7 + 512
"""alpha_a's hidden units per frame (the Nature CNN on 84 x 84 x 4 inputs)."""


def mlp_params(L: int, h: int, d: int, a: int) -> int:
    """Parameters of ``mlp(L, h)`` from ``d`` inputs to ``a`` outputs (``L`` may be 10^9)."""
    if L == 0:
        return d * a + a
    return d * h + h + (L - 1) * (h * h + h) + h * a + a


def cnn_params(level: int, a: int) -> int:
    """Parameters of alpha_a above an encoder of ``level`` layers, with ``a`` actions."""
    from distillhub.learners.cnn import layer_shapes

    return sum(math.prod(shape) + shape[0] for _, shape in layer_shapes(a)[level:])
