"""How a cell is evaluated, as one value: :class:`EvalOptions`.

The same settings travel from ``distillhub eval``'s flags and the API (``dh.evaluate(ds, n_learners=20)``)
through :func:`~distillhub.evaluate.tables.evaluate_table` and
:func:`~distillhub.evaluate.tables.evaluate_arch_grid` to the evaluator,
``core.evaluate(dataset, dist, **opts.cell_kwargs())``. Carried as one value, no layer can drop one.
This module imports no torch: the CLI builds its options before it knows it will evaluate anything.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from distillhub.errors import DistillhubTypeError, InvalidArgumentError, InvalidArgumentTypeError, did_you_mean

if TYPE_CHECKING:
    import torch

    from distillhub.dataset import Dataset
    from distillhub.evaluate.obsnorm import ObsNorm
    from distillhub.tasks import Task

__all__ = ["MAX_EPISODE_STEPS", "EvalOptions"]

MAX_EPISODE_STEPS = 10**8
"""Most agent steps an episode may be capped at (``max_steps``): Atari's own limit is 27,000 steps, and ALE counts
frames, four a step, in a 32-bit integer; a cap of 10^30 would overflow the step counters."""


@dataclass(frozen=True)
class EvalOptions:
    """The settings of every (dataset, distribution) cell of an evaluation; the defaults are the paper's
    protocol (100 learners x 100 episodes)."""

    n_learners: int = 100
    """Learners sampled and trained one step per cell (for the random agent: agents)."""
    n_episodes: int = 100
    """Episodes each learner plays, with sampled actions."""
    seed: int = 0
    """Seed of the learners' initialisations and of the episodes: the same seed gives the same table."""
    device: str | torch.device | None = "cpu"
    """``cpu``, ``cuda``, ``cuda:N``, or ``auto`` (CUDA when present)."""
    max_envs: int = 20_000
    """Most episodes played at once: learners are trained and played in chunks of ``max_envs // n_episodes``."""
    max_steps: int | None = None
    """Truncate every episode after this many agent steps (None: the environment's own limit)."""
    obs_norm: str | dict | ObsNorm = "auto"
    """Where a MuJoCo dataset's observation statistics come from: ``auto`` (the dataset's own), ``dataset``,
    ``warmup``, ``fixed-point``, a mapping such as ``{method: fixed-point, tol: 0.005}`` or an object such as
    ``FixedPoint(tol=1e-3)`` (see :mod:`distillhub.evaluate.obsnorm`)."""
    warmup_steps: int = 1000
    """Steps of the warm-up that ``obs_norm="warmup"`` and ``"fixed-point"`` start from."""
    env: str | Task | None = None
    """The environment to score in (``Hopper-v4``, ``cartpole-2d``; None: the dataset's own). It must be the
    one the dataset was distilled on: another version or another task is refused."""
    precision: str = "float32"
    """Dtype the trained Atari learners play in: ``float32`` or ``bfloat16`` (training stays float32)."""
    pipeline: str | None = None
    """Atari preprocessing to play on: None or ``dataset`` (the card's), ``ale-vector`` or ``gymnasium``."""
    protocol: str = "v2"
    """The evaluation protocol (docs/protocol.md#evaluation): ``v2`` (fixed chunks of 25 learners: the same numbers
    on any number of workers) or ``v1`` (as results made before v2 were, bit for bit)."""
    random_agent: bool = False
    """Also score the uniform random agent, one row per dataset, with the same counts, seed and ``max_steps``."""

    def __post_init__(self) -> None:
        """Refuse a field of the wrong type or out of its range, in one line naming it: the same rules for
        ``eval``'s flags, the API's keyword arguments and a table definition's values."""
        most = 2**63 - 1  # a count beyond int64 is no count (and overflows the memory estimate's floats)
        counts = {"n_learners": (1, most), "n_episodes": (1, most), "seed": (0, 2**64 - 1), "max_envs": (1, most),
                  "max_steps": (1, MAX_EPISODE_STEPS), "warmup_steps": (1, MAX_EPISODE_STEPS)}
        for name, (low, high) in counts.items():
            value = getattr(self, name)
            if value is None and name == "max_steps":
                continue
            if isinstance(value, bool) or not hasattr(value, "__index__"):
                raise InvalidArgumentTypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}",
                                               argument=name)
            number = int(value.__index__())
            if not low <= number <= high:
                bound = f"from {low} to {high}" if high != most else f">= {low}"
                raise InvalidArgumentError(f"{name} must be an integer {bound}, got {number}", argument=name)
            object.__setattr__(self, name, number)  # a numpy integer becomes an int
        import sys

        torch = sys.modules.get("torch")  # a torch.device can only come from a loaded torch
        kinds = {"device": (str, type(None), *((torch.device,) if torch else ())), "precision": (str,),
                 "pipeline": (str, type(None)), "random_agent": (bool,)}
        for name, allowed in kinds.items():
            if not isinstance(getattr(self, name), allowed):
                raise InvalidArgumentTypeError(f"{name} must be {_TYPE_NAMES[name]}, got "
                                               f"{type(getattr(self, name)).__name__}", argument=name)
        if not (self.env is None or isinstance(self.env, str) or hasattr(self.env, "env_id")):
            raise InvalidArgumentTypeError(f"env must be {_TYPE_NAMES['env']}, got {type(self.env).__name__}",
                                           argument="env")

    @classmethod
    def of(cls, options: EvalOptions | None = None, /, **settings: Any) -> EvalOptions:
        """``options`` (default: the defaults) with ``settings`` replacing fields by name, as the API's and
        the tables' keyword arguments do; a name that is no field is refused with a did-you-mean."""
        if options is not None and not isinstance(options, EvalOptions):
            raise DistillhubTypeError(f"options must be an EvalOptions, got {type(options).__name__}",
                                      argument="options")
        names = [f.name for f in dataclasses.fields(cls)]
        for key in settings:
            if key not in names:
                raise DistillhubTypeError(f"unknown evaluation setting `{key}`{did_you_mean(key, names)}; the settings "
                                          f"are EvalOptions' fields: {', '.join(names)}", argument=key)
        return dataclasses.replace(options or cls(), **settings)

    def replace(self, **changes: Any) -> EvalOptions:
        """A copy with ``changes`` applied (field names, as :meth:`of`)."""
        return EvalOptions.of(self, **changes)

    def cell_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`distillhub.evaluate.core.evaluate`: every field but ``random_agent``
        (which asks a table for :func:`~distillhub.evaluate.core.evaluate_random`'s row)."""
        kwargs = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        del kwargs["random_agent"]
        return kwargs

    def random_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`distillhub.evaluate.core.evaluate_random` (the random agent has
        no learners to train, normalise or cast: it takes the counts, seed, device and ``max_steps``)."""
        return {"n_agents": self.n_learners, "n_episodes": self.n_episodes, "seed": self.seed, "device": self.device,
                "max_steps": self.max_steps}

    def check(self, dataset: Dataset) -> None:
        """Refuse, before any cell runs, an option ``dataset`` cannot take: an ``env`` that is not its own, a
        ``precision`` or ``pipeline`` for a dataset that is not Atari, an ``obs_norm`` it cannot use."""
        from distillhub.evaluate.obsnorm import check_obs_norm
        from distillhub.evaluate.play import play_dtype, play_task, scoring_task

        scoring_task(dataset, self.env)
        play_dtype(self.precision, dataset)
        play_task(dataset, self.pipeline)
        check_obs_norm(self.obs_norm, dataset)


_TYPE_NAMES = {"device": "a device name (cpu, cuda, cuda:N, auto), a torch.device or None",
               "precision": "a name (float32, bfloat16)", "pipeline": "a name (dataset, ale-vector, gymnasium) or None",
               "random_agent": "True or False", "env": "an environment id (Hopper-v4, cartpole-2d), a Task or None"}
