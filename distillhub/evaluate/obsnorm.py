"""Where a MuJoCo cell's observation statistics come from (docs/protocol.md#environments).

A continuous-control dataset is distilled with a running mean/variance normaliser, and its ``x`` lives
in that normalised space, so its learners only act well on observations normalised the same way. Each
way of getting the statistics is one object with one method, ``norm(dataset, play)``, returning the
frozen normaliser and the sentence the result's note carries:

- :class:`DatasetStats` (``dataset``): the ``obs_mean``/``obs_var`` the dataset ships.
- :class:`Warmup` (``warmup``): the trained learners play one episode each (capped) through a running
  normaliser that starts at mean 0, variance 1; its statistics are then frozen. Cheap, but the
  learners act on badly normalised observations while it runs (on the authors' Hopper a warm-up
  episode lasts about 24 steps), so it averages over states they rarely visit once normalised.
- :class:`FixedPoint` (``fixed-point``): the statistics the learners' own visits converge to. From the
  warm-up's statistics, repeat: freeze the current statistics, let the trained learners play a fixed
  number of steps in auto-resetting environments (as the authors' training rollouts ran, resets
  included), and fold the raw observations they visited into the statistics (pooled with everything
  gathered so far, as a running normaliser does); stop when the statistics stop moving (``tol``) or
  after ``max_iter`` iterations. The authors' running normaliser was gathered on the states their own
  learners visited during distillation, not on a random or badly normalised policy's; at a fixed point
  the learners' visits reproduce the statistics they act under. Only the learners being scored
  interact with the environment, within the cell's protocol (the same learners, the cell's seed).

Measured on the authors' eight sets (``eval/mujoco_fixed_point.yaml``, 20 learners x 5 episodes): the
fixed point raises Ant, HumanoidStandup and InvertedDoublePendulum, lowers Hopper, Humanoid and Walker2d,
and leaves HalfCheetah and Reacher where the warm-up puts them; neither estimate reaches the paper's
numbers (Ant is the one environment within its mean ± 2 std), so the statistics alone do not explain
the gap. On Hopper the iteration does reach a fixed point (residual 0.025) at a third of the warm-up's
score.

Each fixed-point iteration draws from its own generator, derived from the cell seed with
``numpy.random.SeedSequence`` (as the evaluator derives its seeds); the warm-up and the scored episodes
draw from the cell's episode generator exactly as ``warmup`` does, so the two methods score the same
episode seeds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch

from distillhub.envs.mujoco import RunningNorm
from distillhub.errors import DistillhubError

__all__ = [
    "OBS_NORMS", "DatasetStats", "FixedPoint", "FixedPointTrace", "LearnerPlay", "ObsNorm", "Warmup", "check_obs_norm",
    "get_obs_norm", "pool", "relative_change",
]

OBS_NORMS = ("auto", "dataset", "warmup", "fixed-point")
FIXED_POINT_STREAM = 0x0B5  # spawn-key tag of the fixed-point iterations' seeds (other streams never use it)


@dataclass
class LearnerPlay:
    """The trained learners of one MuJoCo cell, as the statistics estimates need them.

    ``policy`` maps ``[n, B, obs]`` normalised observations to action means, ``sample`` turns those
    into actions; ``generator`` is the cell's episode generator (the warm-up draws from it).
    """

    task: Any
    policy: Callable[[torch.Tensor], torch.Tensor]
    sample: Callable[[torch.Tensor, torch.Generator], torch.Tensor]
    n_policies: int
    seed: int
    device: torch.device | str
    generator: torch.Generator

    def warmup(self, steps: int) -> RunningNorm:
        """One episode per learner, capped at ``steps``, through a running normaliser; then frozen."""
        from distillhub.evaluate.rollout import score_policies

        norm = RunningNorm(self.task.obs_dim)
        score_policies(self.policy, self.task, self.n_policies, 1, generator=self.generator, device=self.device,
                       max_steps=steps, sample=self.sample, norm=norm)
        norm.frozen = True
        return norm

    def visit(self, norm: RunningNorm, steps: int, generator: torch.Generator) -> RunningNorm:
        """The mean and variance of the raw observations the learners visit in ``steps`` steps each,
        acting on observations normalised by the frozen ``norm``. Environments auto-reset, so every
        learner contributes ``steps + 1`` observations whatever its episodes' lengths."""
        seen = RunningNorm(self.task.obs_dim)
        seen.count = 0.0  # exact batch statistics: no prior
        env = self.task.batched_env((self.n_policies, 1), device=self.device, norm=_Watch(norm, seen))
        try:
            obs = env.reset(generator)
            for _ in range(steps):
                obs, *_ = env.step(self.sample(self.policy(obs), generator))
        finally:
            env.close()
        seen.frozen = True
        return seen


class _Watch:
    """Normalise with a frozen ``norm`` while ``seen`` accumulates the raw observations."""

    def __init__(self, norm: RunningNorm, seen: RunningNorm) -> None:
        self.norm, self.seen = norm, seen

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        self.seen.update(x)
        return self.norm(x)


class ObsNorm(Protocol):
    """What ``evaluate`` relies on: a name and the frozen normaliser for a cell, with its note."""

    @property
    def name(self) -> str: ...

    def norm(self, dataset, play: LearnerPlay) -> tuple[RunningNorm, str]: ...


@dataclass(frozen=True)
class DatasetStats:
    """The dataset's own frozen ``obs_mean``/``obs_var``."""

    name: str = field(default="dataset", init=False)

    def norm(self, dataset, play: LearnerPlay) -> tuple[RunningNorm, str]:
        _require_stats(dataset)
        ex = dataset.extras
        return (RunningNorm(play.task.obs_dim, ex["obs_mean"], ex["obs_var"], frozen=True),
                "observation normalisation: the dataset's frozen obs_mean/obs_var")


@dataclass(frozen=True)
class Warmup:
    """A ``steps``-step warm-up of the trained learners with a running normaliser, then frozen."""

    steps: int = 1000
    name: str = field(default="warmup", init=False)

    def __post_init__(self) -> None:
        _check_positive("warm-up steps", self.steps)

    def norm(self, dataset, play: LearnerPlay) -> tuple[RunningNorm, str]:
        return (play.warmup(self.steps),
                f"observation normalisation: estimated by a {self.steps}-step warm-up (running mean/var), then frozen")


@dataclass(frozen=True)
class FixedPoint:
    """The statistics the trained learners' own visits converge to (see the module docstring).

    Each iteration freezes the current statistics, lets the learners play ``steps`` steps each under
    them, and folds the raw observations they visited into the statistics: ``pooled`` (the default)
    adds them to everything gathered so far, a running mean and variance as the authors' normaliser
    kept; otherwise they replace the statistics (the plain iteration ``s <- F(s)``, which on the
    authors' Hopper and Walker2d sets alternates between two states, the learners standing still under
    one and falling at once under the other, and never settles). Convergence is measured by
    :func:`relative_change` between consecutive statistics; the note also gives the *residual*, how
    far the last visits' own statistics are from the statistics they were made under (0 at an exact
    fixed point; pooling shrinks the change per iteration but not the residual).
    """

    tol: float = 1e-2
    """Stop once the relative change of the statistics falls below this."""
    max_iter: int = 8
    """At most this many iterations after the warm-up."""
    steps: int = 1000
    """Steps each learner plays per iteration (auto-resetting, so episodes may restart)."""
    warmup_steps: int = 1000
    """Length of the warm-up the iteration starts from (as ``Warmup``)."""
    pooled: bool = True
    """Add each iteration's visits to the statistics gathered so far (False: replace them)."""
    name: str = field(default="fixed-point", init=False)

    def __post_init__(self) -> None:
        if isinstance(self.tol, bool) or not (isinstance(self.tol, (int, float)) and np.isfinite(self.tol)
                                               and self.tol > 0):
            raise DistillhubError(f"fixed-point tol must be a positive number, got {self.tol!r}")
        _check_positive("fixed-point max_iter", self.max_iter)
        _check_positive("fixed-point steps", self.steps)
        _check_positive("warm-up steps", self.warmup_steps)
        if not isinstance(self.pooled, bool):
            raise DistillhubError(f"fixed-point pooled must be true or false, got {self.pooled!r}")

    def iterate(self, play: LearnerPlay) -> FixedPointTrace:
        """Run the iteration; the trace holds the final statistics and how it got there."""
        norm = play.warmup(self.warmup_steps)
        trace = FixedPointTrace(self, norm)
        for i, g in enumerate(iteration_generators(play.seed, self.max_iter)):
            seen = play.visit(norm, self.steps, g)
            new = pool(norm, seen) if self.pooled else seen
            change = relative_change(norm, new)
            if not np.isfinite(change):
                raise DistillhubError(f"fixed-point observation statistics became non-finite at iteration {i + 1}")
            trace.changes.append(change)
            trace.residuals.append(relative_change(norm, seen))
            trace.norm = norm = new
            if change < self.tol:
                break
        return trace

    def norm(self, dataset, play: LearnerPlay) -> tuple[RunningNorm, str]:
        trace = self.iterate(play)
        return trace.norm, trace.note(play.n_policies)


@dataclass
class FixedPointTrace:
    """The outcome of :meth:`FixedPoint.iterate`: the final frozen normaliser, each iteration's
    relative change of the statistics and its residual (see :class:`FixedPoint`)."""

    settings: FixedPoint
    norm: RunningNorm
    changes: list[float] = field(default_factory=list)
    residuals: list[float] = field(default_factory=list)

    @property
    def iterations(self) -> int:
        return len(self.changes)

    @property
    def converged(self) -> bool:
        return bool(self.changes) and self.changes[-1] < self.settings.tol

    def note(self, n_policies: int) -> str:
        s = self.settings
        verdict = (f"converged after {self.iterations}" if self.converged
                   else f"did not converge in {self.iterations}")
        return (f"observation normalisation: fixed point of the learners' visited-state mean/var "
                f"({'pooled' if s.pooled else 'replaced'} each iteration, from a {s.warmup_steps}-step warm-up; "
                f"{verdict} iteration(s) of {n_policies} learners x {s.steps} steps, final relative change "
                f"{self.changes[-1]:.3g} (tol {s.tol:g}), residual {self.residuals[-1]:.2g}), then frozen")


def pool(a: RunningNorm, b: RunningNorm) -> RunningNorm:
    """The mean and variance of ``a``'s and ``b``'s observations together (weighted by their counts),
    frozen."""
    out = RunningNorm(a.mean.numel(), a.mean, a.var)
    out.count = a.count
    delta, tot = b.mean - a.mean, a.count + b.count
    out.mean = a.mean + delta * b.count / tot
    out.var = (a.var * a.count + b.var * b.count + delta.pow(2) * a.count * b.count / tot) / tot
    out.count, out.frozen = tot, True
    return out


def iteration_generators(seed: int, n: int):
    """One CPU generator per fixed-point iteration, each from ``SeedSequence(seed)`` with its own spawn key."""
    for i in range(n):
        state = np.random.SeedSequence(seed, spawn_key=(FIXED_POINT_STREAM, i)).generate_state(1, dtype=np.uint64)
        yield torch.Generator().manual_seed(int(state[0]) & (2**63 - 1))


def relative_change(old: RunningNorm, new: RunningNorm) -> float:
    """How far ``new``'s statistics moved from ``old``'s, as a fraction: the larger of
    RMS((mean_new - mean_old) / std_old) and RMS((std_new - std_old) / std_old) over the dimensions,
    with std = sqrt(var + 1e-8) as the normaliser uses it. The mean is measured in standard deviations
    because that is what the learners see: their normalised input shifts by exactly that much."""
    from distillhub.envs.mujoco import EPS

    s_old, s_new = torch.sqrt(old.var + EPS), torch.sqrt(new.var + EPS)
    d_mean = ((new.mean - old.mean) / s_old).pow(2).mean().sqrt()
    d_std = ((s_new - s_old) / s_old).pow(2).mean().sqrt()
    return float(torch.maximum(d_mean, d_std))


def has_stats(dataset) -> bool:
    return "obs_mean" in dataset.extras and "obs_var" in dataset.extras


def get_obs_norm(value: str | dict | ObsNorm, dataset, *, warmup_steps: int = 1000) -> ObsNorm:
    """The :class:`ObsNorm` for ``value``: a name from ``OBS_NORMS``, a mapping such as
    ``{method: fixed-point, tol: 0.005}`` (from a table definition), or an object (returned as is).
    ``auto`` is the dataset's statistics when it ships them and an error otherwise."""
    if isinstance(value, dict):
        opts = dict(value)
        method = opts.pop("method", None)
        kinds: dict[str, type[Warmup | FixedPoint]] = {"warmup": Warmup, "fixed-point": FixedPoint}
        if method not in kinds:
            raise DistillhubError(f"obs_norm `method` must be warmup or fixed-point to take settings, got `{method}`")
        known = {f for f in kinds[method].__dataclass_fields__ if f != "name"}
        unknown = set(opts) - known
        if unknown:
            raise DistillhubError(f"obs_norm {method}: unknown setting(s) {', '.join(sorted(unknown))}; "
                                  f"known: {', '.join(sorted(known))}")
        return kinds[method](**opts)
    if not isinstance(value, str):
        return value
    if value not in OBS_NORMS:
        raise DistillhubError(f"--obs-norm must be one of {', '.join(OBS_NORMS)}, got `{value}`")
    if value == "auto":
        if has_stats(dataset):
            return DatasetStats()
        raise DistillhubError(
            f"dataset `{dataset.name}` ships no observation statistics (obs_mean/obs_var); pass --obs-norm "
            "fixed-point to estimate them from the states its trained learners visit, or --obs-norm warmup for a "
            "quicker warm-up with a running normaliser, before scoring"
        )
    if value == "dataset":
        return DatasetStats()
    if value == "warmup":
        return Warmup(warmup_steps)
    return FixedPoint(warmup_steps=warmup_steps)


def check_obs_norm(value: str | dict | ObsNorm, dataset) -> None:
    """Refuse an observation normalisation a dataset cannot take, before anything runs: one other than
    ``auto`` on a dataset without continuous observations to normalise, or ``auto`` on a MuJoCo dataset
    that ships no statistics."""
    if not dataset.task.impl.normalises_observations:
        if value != "auto":
            name = value if isinstance(value, str) else getattr(value, "name", value)
            raise DistillhubError(f"--obs-norm {name} is for MuJoCo datasets (normalised observations); "
                                  f"`{dataset.name}` is a {dataset.task.family} dataset: drop --obs-norm")
        return
    if isinstance(get_obs_norm(value, dataset), DatasetStats):
        _require_stats(dataset)


def _require_stats(dataset) -> None:
    if not has_stats(dataset):
        raise DistillhubError(
            f"dataset `{dataset.name}` has no obs_mean/obs_var; pass --obs-norm fixed-point (or warmup) to estimate "
            "them")


def _check_positive(what: str, v) -> None:
    if not isinstance(v, int) or isinstance(v, bool) or v < 1:
        raise DistillhubError(f"{what} must be a positive integer, got {v!r}")
