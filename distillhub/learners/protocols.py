"""The contract of a batch of learners, named (:class:`Learners`): what the evaluator and ``Dataset.train``
use of ``LearnerBatch`` and ``CNNBatch``. ``runtime_checkable`` for the tests; a type checker holds the
signatures. Importing this module imports no torch."""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from collections.abc import Sequence

    import torch
    from typing_extensions import Self

    from distillhub.learners.spec import LearnerSpec

__all__ = ["Learners"]


@runtime_checkable
class Learners(Protocol):
    """A batch of ``n`` learners trained and played together, in the batch's own order (``order[i]`` is
    the caller's position of the ``i``-th learner; :meth:`unsort` maps per-learner results back). What
    the evaluator and ``Dataset.train`` use of ``LearnerBatch`` and ``CNNBatch``."""

    @property
    def n(self) -> int: ...

    @property
    def specs(self) -> list[LearnerSpec]:
        """The learners' specs, in the batch's order."""
        ...

    @property
    def order(self) -> torch.Tensor: ...

    @property
    def device(self) -> torch.device:
        """Where the learners' parameters are."""
        ...

    @property
    def param_stacks(self) -> Sequence[Sequence[torch.Tensor]]:
        """Every parameter, in stacks of tensors whose first axis is the learner, the stacks in the batch's
        order (a ``LearnerBatch``: one per ``MLPStack``; a ``CNNBatch``: one)."""
        ...

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Per-learner inputs ``[n, B, *obs]`` (or ``[B, *obs]`` shared) to outputs ``[n, B, out]``."""
        ...

    def trained(self, x: torch.Tensor, y: torch.Tensor, lr: torch.Tensor | float) -> Self:
        """Every learner after one SGD step on ``(x, y)``."""
        ...

    def unsort(self, values: torch.Tensor) -> torch.Tensor:
        """A per-learner tensor from the batch's order back to the caller's."""
        ...

    def cast(self, dtype: torch.dtype) -> Self:
        """These learners for inference in ``dtype`` (their family's ``precisions`` say which)."""
        ...
