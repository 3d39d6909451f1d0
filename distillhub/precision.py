"""Compute precision: the ``--precision`` names, torch's autocast for them, and whether a device has native
bfloat16. The evaluator and the trainers share these rules."""

from __future__ import annotations

import contextlib

import torch

from distillhub.errors import DistillhubError

__all__ = ["PRECISIONS", "autocast", "fast_bfloat16", "frames_for", "resolve_precision"]

PRECISIONS = {"float32": torch.float32, "bfloat16": torch.bfloat16}


def autocast(precision: str, device: str | torch.device = "cpu"):
    """The forward passes' compute dtype as a context: ``torch.autocast`` for ``bfloat16`` (matmuls and
    convolutions in bfloat16, reductions and losses in float32), nothing for ``float32``. The names are
    the evaluator's ``--precision`` choices, or ``auto`` (:func:`resolve_precision`)."""
    precision = resolve_precision(precision, device)
    if precision not in PRECISIONS:
        raise DistillhubError(f"--precision must be one of {', '.join(PRECISIONS)} or auto, got `{precision}`")
    dtype = PRECISIONS[precision]
    if dtype == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device).type, dtype=dtype)


def fast_bfloat16(device: str | torch.device = "cpu") -> bool:
    """Whether ``device`` runs bfloat16 convolutions and matmuls natively: a CUDA device that supports
    bfloat16, or a CPU with AMX or AVX512-BF16. Elsewhere torch emulates them, and bfloat16 is slower than
    float32 (Atari's level-4 training step: about 1.5x on an AVX512 Xeon without either)."""
    dev = torch.device(device)
    if dev.type == "cuda":
        return torch.cuda.is_bf16_supported()
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()
                or getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> str:
    """``--precision auto``: bfloat16 where ``device`` computes it natively (:func:`fast_bfloat16`), else
    float32. Any other name is returned as it is (:func:`autocast` checks it)."""
    if precision != "auto":
        return precision
    return "bfloat16" if fast_bfloat16(device) else "float32"


def frames_for(obs: torch.Tensor, precision: str) -> torch.Tensor:
    """Image observations ``[B, C, H, W]`` cast once to ``precision``'s compute dtype, so that networks reading
    the same minibatch (a policy and its critic) do not each cast it inside autocast: the same values, one
    copy instead of two. Vector observations are returned as they are (their first op need not be autocast)."""
    dtype = PRECISIONS.get(precision, torch.float32)
    return obs.to(dtype) if obs.dim() == 4 and obs.is_floating_point() and dtype != torch.float32 else obs
