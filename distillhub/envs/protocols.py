"""The contracts of distillhub's environments, named: what a caller may rely on of an environment it is handed.

* :class:`BatchedEnv`: the evaluator's batch of episodes, one per slot (``BatchedNDCartPole``,
  ``BatchedAtari``, ``BatchedMuJoCo``, the gym family's episodes); :class:`PipelinedEnv` the extension an
  env with emulator ``parts`` adds (``BatchedAtari``), and :class:`EnvPart` one such part;
* :class:`TrainEnv`: the auto-resetting environments PPMO and PPO train in, whose state checkpoints
  (:mod:`distillhub.envs.training`, ``GymTrainEnv``).

Every implementation has every member, with a default where it has nothing to say (``parts = ()``,
``supports_reorder = False``, ``close()`` doing nothing, ``norm = None``), so callers ask the object
instead of probing it with ``getattr``. The protocols are ``runtime_checkable`` for the tests
(``isinstance`` checks that the members exist, not their types); a type checker holds the signatures.
Importing this module imports neither torch nor an emulator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from collections.abc import Sequence

    import torch

    from distillhub.envs.norm import RunningNorm

__all__ = ["BatchedEnv", "EnvPart", "PipelinedEnv", "StepResult", "TrainEnv"]

StepResult = tuple["torch.Tensor", "torch.Tensor", "torch.Tensor", "torch.Tensor"]
"""``(obs, reward, terminated, truncated)`` of one step, each shaped like the batch (``obs`` with the
observation's shape after it)."""


@runtime_checkable
class EnvPart(Protocol):
    """A group of a batch's slots whose emulators step on their own (see :class:`PipelinedEnv`)."""

    @property
    def index(self) -> tuple[slice, ...]:
        """The part's slots: slices into the batch shape, so a block of it."""
        ...

    @property
    def axis(self) -> int:
        """The axis the batch is split along: 0, a block of policies; 1, a block of every policy's episodes."""
        ...


@runtime_checkable
class BatchedEnv(Protocol):
    """``batch_shape`` episodes advanced together, one per slot, which never auto-reset: once a slot's
    episode ends it stays ``done`` and earns reward 0 until the next :meth:`reset`. What
    :func:`distillhub.evaluate.rollout.run_episodes` plays."""

    @property
    def batch_shape(self) -> tuple[int, ...]: ...

    @property
    def device(self) -> torch.device: ...

    @property
    def done(self) -> torch.Tensor:
        """Boolean, ``batch_shape``: which slots' episodes have ended."""
        ...

    @property
    def supports_reorder(self) -> bool:
        """Whether :meth:`reorder` can permute the episodes (pure-tensor physics can; emulators cannot). The
        rollout compacts the running episodes to the front only where it can."""
        ...

    @property
    def parts(self) -> Sequence[EnvPart]:
        """Emulator groups that step on their own: none, or one, for an env that steps all at once. An env
        with two or more parts is a :class:`PipelinedEnv`."""
        ...

    def reset(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Start every slot's episode (seeded from ``generator``); the observations."""
        ...

    def step(self, actions: torch.Tensor) -> StepResult:
        """Advance every running slot by ``actions`` (``batch_shape`` plus the action's shape)."""
        ...

    def observation(self) -> torch.Tensor:
        """The latest observations, ``[*batch_shape, *obs]``."""
        ...

    def reorder(self, index: torch.Tensor) -> None:
        """Permute the episodes along the last batch axis (``index`` has ``batch_shape``); only where
        :attr:`supports_reorder`."""
        ...

    def close(self) -> None:
        """Release the emulators (nothing to do for pure-tensor physics)."""
        ...


@runtime_checkable
class PipelinedEnv(BatchedEnv, Protocol):
    """A :class:`BatchedEnv` whose :attr:`parts` step on their own: ``send`` starts a part's step and
    returns at once, ``recv`` waits for it, so a rollout can compute one part's actions while the other
    parts' emulators run (``BatchedAtari`` with ale-py's C++ threads)."""

    def part_observation(self, part: Any) -> torch.Tensor:
        """The latest observations of ``part``'s slots."""
        ...

    def send(self, part: Any, actions: torch.Tensor) -> None:
        """Start one step of ``part``'s slots (``actions`` shaped like the part)."""
        ...

    def recv(self, part: Any) -> StepResult:
        """Wait for ``part``'s step and account it as :meth:`BatchedEnv.step` does; that part's result."""
        ...


@runtime_checkable
class TrainEnv(Protocol):
    """``n_envs`` auto-resetting environments for PPMO and PPO: a finished episode is replaced by a fresh
    one when the trainer says so, and the whole state checkpoints so that ``--resume`` continues bit for
    bit (see :mod:`distillhub.envs.training`)."""

    @property
    def norm(self) -> RunningNorm | None:
        """The running observation normaliser whose statistics a dataset ships frozen (MuJoCo), else None."""
        ...

    def reset(self, generator: torch.Generator) -> torch.Tensor:
        """Start every environment (seeded from ``generator``); the observations ``[n_envs, *obs]``."""
        ...

    def step(self, actions: torch.Tensor) -> StepResult:
        """One step of every environment; ``obs`` is the step's own result (before any restart)."""
        ...

    def reset_done(self, done: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Restart the environments where ``done``; the observations to continue from."""
        ...

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue exactly, as tensors and plain values (no pickles)."""
        ...

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`get_state`."""
        ...

    def close(self) -> None:
        ...
