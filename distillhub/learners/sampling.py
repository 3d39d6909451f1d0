"""Actions from logits: Gumbel-max sampling with an explicit generator, shared by the evaluator's rollouts and
the training policies."""

from __future__ import annotations

import torch

__all__ = ["gumbel_argmax", "sample_actions"]


def sample_actions(logits: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Sample from softmax(logits) along the last axis (Gumbel-max, one uniform per logit)."""
    return gumbel_argmax(logits, torch.rand(logits.shape, generator=generator, device=logits.device, dtype=logits.dtype))


def gumbel_argmax(logits: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """The action Gumbel-max picks from ``logits`` with the uniforms ``u`` (same shape)."""
    return torch.argmax(logits - torch.log(-torch.log(u)), dim=-1)
