"""A user's own ``torch.nn.Module`` as a learner or a policy: the checks that turn what would be a
raw PyTorch error deep inside ``torch.func`` (a wrong input size, a tuple returned, BatchNorm
updating its statistics, float64 weights, integer logits) into one line that names the problem and
the fix (:class:`~distillhub.errors.InvalidModelError`).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from distillhub.errors import DistillhubError, InvalidModelError

__all__ = ["check_module", "checked_output", "run_module"]

# what a user's forward pass may raise on inputs it cannot take (not KeyboardInterrupt, not our own errors)
_FORWARD_ERRORS = (RuntimeError, TypeError, ValueError, IndexError, AttributeError, NotImplementedError,
                   AssertionError, KeyError, ZeroDivisionError)


def check_module(module, what: str) -> None:
    """Refuse what one-step training or scoring cannot handle, before anything runs: not a module,
    parameters that are not float32 (or are on the meta device), BatchNorm in training mode."""
    if not isinstance(module, torch.nn.Module):
        raise InvalidModelError(f"{what}: expected a torch.nn.Module, got {type(module).__name__}")
    for name, p in module.named_parameters():
        if p.is_meta:
            raise InvalidModelError(f"{what}: parameter `{name}` is on the meta device (it holds no values); "
                                    "initialise the module on cpu or cuda")
        if p.dtype != torch.float32:
            raise InvalidModelError(f"{what}: parameter `{name}` is {p.dtype}; datasets and observations are "
                                    "float32, so the module must be too: call module.float()")
    for name, m in module.named_modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm) and m.training and m.track_running_stats:
            raise InvalidModelError(
                f"{what}: `{name or type(m).__name__}` is {type(m).__name__} in training mode, which updates its "
                "running statistics in the forward pass; one SGD step through torch.func cannot do that: call "
                "module.eval() to use its running statistics, or use LayerNorm"
            )


def checked_output(out, shape: tuple[int, ...] | None, what: str, x_shape) -> torch.Tensor:
    """``out`` if it is a floating-point tensor of ``shape`` (any shape for ``None``), else a line naming
    what it is instead."""
    if not isinstance(out, torch.Tensor):
        of = f" of shape {list(shape)}" if shape is not None else " of [B, n_actions]"
        raise InvalidModelError(f"{what}: the module returned {type(out).__name__} for x {list(x_shape)}; it must "
                                f"return one tensor{of} (logits or action means)")
    if not (out.is_floating_point() and out.dtype in (torch.float32, torch.bfloat16, torch.float16, torch.float64)):
        raise InvalidModelError(f"{what}: the module returned {out.dtype} outputs; logits must be floating point "
                                "(float32)")
    if shape is not None and tuple(out.shape) != tuple(shape):
        raise InvalidModelError(f"{what}: the module maps x {list(x_shape)} to {list(out.shape)}, but "
                                f"{list(shape)} is needed (one output per action)")
    return out


def run_module(fn: Callable[[torch.Tensor], object], x: torch.Tensor, shape: tuple[int, ...] | None, what: str) -> torch.Tensor:
    """``fn(x)`` (a forward pass of the user's module), checked by :func:`checked_output`; an exception
    from the user's code becomes one line that says the module could not take ``x``."""
    try:
        out = fn(x)
    except DistillhubError:
        raise
    except _FORWARD_ERRORS as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise InvalidModelError(f"{what}: the module failed on x of shape {list(x.shape)} ({type(exc).__name__}: "
                                f"{first}); it must map [B, *observation] to [B, n_actions]") from None
    return checked_output(out, shape, what, x.shape)
