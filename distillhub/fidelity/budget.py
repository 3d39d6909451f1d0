"""A parameter-matched search space: only the architectures whose parameter count is near a target.

In a space that varies depth and width, the parameter count alone ranks architectures about as PPO does
(Spearman 0.88-0.93 on the committed cart-pole studies), so a proxy that only learns "bigger is better"
looks good there. Within a parameter budget (``ParamBudget(5000, 0.15)``: every architecture within
+-15% of 5,000 parameters on the task's input and output sizes) size cannot explain the ranking, and what
is left for a proxy is depth, width at fixed size, activation, initialisation and gain.

:func:`sample_within` draws from the space's own seed stream (the one :meth:`SearchSpace.sample` draws
from: the same seed gives the same architectures, and a budget keeps the in-budget ones of that sequence
in order), skipping architectures outside the budget or seen before, until it has ``n``; the number of
draws is bounded, so an unsatisfiable budget is refused in one line instead of sampling forever.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from distillhub.errors import InvalidSettingsError
from distillhub.learners.space import SearchSpace
from distillhub.learners.spec import LearnerSpec
from distillhub.tasks import Task

__all__ = ["MAX_DRAWS_PER_ARCH", "ParamBudget", "sample_within"]

MAX_DRAWS_PER_ARCH = 500
"""Most draws per architecture asked for (at least 10,000 in all): the built-in ``mlp`` space has about 4% of its
draws within +-15% of any one count between a few hundred and 100,000 parameters on cart-pole."""
_GIVE_UP = 10_000
"""Draws after which a budget that has matched nothing at all is refused (rather than drawing the whole bound)."""


@dataclass(frozen=True)
class ParamBudget:
    """Keep architectures with ``target * (1 - tolerance) <= n_params <= target * (1 + tolerance)``."""

    target: int
    """The parameter count aimed at (of the policy network on the task's observation and action sizes)."""
    tolerance: float = 0.15
    """Relative half-width of the band: 0.15 keeps every count within +-15% of ``target``."""

    def __post_init__(self) -> None:
        t = self.target
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or t < 1:
            raise InvalidSettingsError(f"--param-budget: the target must be a positive number of parameters, got {t!r}")
        tol = self.tolerance
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol) or not 0 <= tol < 1:
            raise InvalidSettingsError(f"--param-budget: the tolerance must be a fraction in [0, 1) (0.15 means "
                                       f"+-15%), got {tol!r}")
        object.__setattr__(self, "target", int(t))
        object.__setattr__(self, "tolerance", float(tol))

    @property
    def low(self) -> int:
        return math.ceil(self.target * (1 - self.tolerance) - 1e-9)

    @property
    def high(self) -> int:
        return math.floor(self.target * (1 + self.tolerance) + 1e-9)

    def __contains__(self, n_params: int) -> bool:
        return self.low <= n_params <= self.high

    def __str__(self) -> str:
        return f"{self.target}:{self.tolerance:g}"

    def describe(self) -> str:
        """``5000 +- 15%``."""
        return f"{self.target} +- {100 * self.tolerance:g}%"

    @classmethod
    def parse(cls, value: Any) -> ParamBudget | None:
        """A budget from the CLI's ``N[:TOL]`` (``5000``, ``5000:0.1``), a definition's mapping ``{target: N,
        tolerance: 0.15}``, a count or a budget; None is no budget. An empty string is refused (a flag given empty
        is a mistake, not "no budget")."""
        if value is None or isinstance(value, ParamBudget):
            return value
        if isinstance(value, dict):
            extra = sorted(set(value) - {"target", "tolerance"})
            if extra or "target" not in value:
                raise InvalidSettingsError("param_budget must be a mapping {target: N, tolerance: 0.15}"
                                           + (f" (unknown key(s) {', '.join(map(str, extra))})" if extra else ""))
            return cls(value["target"], value.get("tolerance", 0.15))
        if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
            return cls(int(value))
        if not isinstance(value, str):
            raise InvalidSettingsError(f"--param-budget must be N or N:TOL (e.g. 5000:0.15), got {type(value).__name__}")
        text = value.strip()
        if not text:
            raise InvalidSettingsError("--param-budget is empty; give a parameter count, e.g. --param-budget 5000 "
                                       "(or 5000:0.1 for +-10%)")
        head, _, tail = text.partition(":")
        try:
            target = int(head.replace("_", ""))
            tolerance = float(tail) if tail else 0.15
        except ValueError:
            raise InvalidSettingsError(f"--param-budget {text!r}: expected N or N:TOL, such as 5000 or 5000:0.15")
        return cls(target, tolerance)


def sample_within(space: SearchSpace, n: int, seed: int, budget: ParamBudget, task: Task, *,
                  max_draws: int | None = None) -> tuple[list[LearnerSpec], int]:
    """``n`` distinct architectures of ``space`` within ``budget`` on ``task``'s sizes, drawn in the order of the
    space's seed stream (see the module docstring), and the number of draws it took. At most ``max_draws``
    (default ``max(10_000, MAX_DRAWS_PER_ARCH * n)``) draws; fewer matches than ``n`` is refused in one line
    that says what the space holds near the budget."""
    bound = max_draws if max_draws is not None else max(_GIVE_UP, MAX_DRAWS_PER_ARCH * n)
    rng = np.random.default_rng(np.random.SeedSequence(seed))  # the stream SearchSpace.sample draws from
    out: list[LearnerSpec] = []
    seen: set[str] = set()
    fewest, most = math.inf, 0
    draws = 0
    while len(out) < n and draws < bound and not (draws >= _GIVE_UP and not out):
        spec = space.sample_one(rng)
        draws += 1
        count = spec.n_params(task.obs_dim, task.n_actions)
        fewest, most = min(fewest, count), max(most, count)
        if count in budget and str(spec) not in seen:
            seen.add(str(spec))
            out.append(spec)
    if not out:
        side = (f"the fewest: {fewest:,}" if fewest > budget.high else f"the most: {most:,}" if most < budget.low
                else f"counts from {fewest:,} to {most:,}, none in {budget.low:,}..{budget.high:,}")
        raise InvalidSettingsError(f"no architecture of space {space.name} has {budget.describe()} parameters on "
                                   f"{task.name} ({side}, in {draws:,} draws)")
    if len(out) < n:
        raise InvalidSettingsError(f"only {len(out)} distinct architectures of space {space.name} have "
                                   f"{budget.describe()} parameters on {task.name} in {draws:,} draws, fewer than the "
                                   f"{n} asked for: widen the tolerance, move the target or ask for fewer (--n-archs)")
    return out, draws
