"""The contract of a training run, named: what :func:`distillhub.distill.runlog.drive`, ``start`` and
``write_run_summary`` expect of ``PPMORun`` and ``PPORun`` (:class:`Run`, with :class:`RunSettings`).
``runtime_checkable`` for the tests; a type checker holds the signatures. Importing it imports no torch."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

if TYPE_CHECKING:
    from pathlib import Path

    from distillhub.tasks import Task

__all__ = ["Run", "RunSettings"]


@runtime_checkable
class RunSettings(Protocol):
    """The budget fields of a run's settings dataclass that the training loop reads (the run summary
    writes every field)."""

    __dataclass_fields__: ClassVar[dict[str, Any]]
    time_budget_s: float
    eval_every: int
    checkpoint_every_s: float
    checkpoint_every: int
    threads: int


@runtime_checkable
class Run(Protocol):
    """A resumable training run (``PPMORun``, ``PPORun``) as :func:`distillhub.distill.runlog.drive`,
    ``start`` and ``write_run_summary`` drive it: the loop counts ``epoch`` and ``elapsed`` and appends
    to ``history``; the run saves and restores itself."""

    @property
    def s(self) -> RunSettings:
        """The run's settings (a dataclass)."""
        ...

    @property
    def task(self) -> Task: ...

    @property
    def out(self) -> Path:
        """The run's folder."""
        ...

    epoch: int
    elapsed: float
    """Training seconds so far (evaluation included), over every resume."""
    history: list[dict[str, Any]]
    """One curve row per (meta-)epoch."""

    @property
    def checkpoint_path(self) -> Path: ...

    def checkpoint(self) -> None:
        """Write the checkpoint (atomically) and the curves."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from a checkpoint (refusing one made with other settings)."""
        ...
