"""Search strategies replayed on a tabular benchmark, one object each, and the ledger of one replay.

Every strategy spends PPO compute on architectures of the table and keeps an incumbent; a :class:`Ledger` counts
the rollouts spent (compute 1.0 = one full PPO run: one architecture, one seed, the whole budget; a run stopped
early counts its share of rollouts) and records the incumbent's regret each time it changes. What a strategy
observes of an architecture is one seed's run (the ledger's draw), never the mean over seeds: that is the truth
regret is measured against.

- :class:`RandomSearch` (``random``): full PPO runs in a random order.
- :class:`Halving` (``sha``, ``asha``, ``hyperband``): successive halving on the PPO learning curves, decided by
  Optuna's pruners (:class:`optuna.pruners.SuccessiveHalvingPruner`, :class:`optuna.pruners.HyperbandPruner`).
  Each trial takes the next architecture of a random order (``study.enqueue_trial``), reports its training
  return after every rollout (``trial.report``) and stops when ``trial.should_prune()`` says so. ``asha`` and
  ``hyperband`` run the trials one after another, Optuna's own way; ``sha`` starts them all at once and advances
  them rollout by rollout together (breadth first, the schedule of synchronous successive halving), each asking
  the same pruner at each step. Optuna's rule is the asynchronous one in both: a trial reaching a rung goes on
  if it is in the top 1/eta of the trials that reached the rung before it (the first always does).
- :class:`Screen` (``screen``): every architecture scored by a proxy (no PPO), then full PPO runs in the proxy's
  order (ties in a random order): after m runs the incumbent is the best observed of the proxy's top m.
- :class:`TPE` (``tpe``): Optuna's TPE sampler over the space's fields, each suggestion mapped to the nearest
  architecture of the table (:func:`nearest`), scored by the proxy, for a number of proxy queries; then full
  PPO runs of the queried architectures in the proxy's order.

Optuna is the ``nas`` extra; ``random`` and ``screen`` need nothing beyond numpy.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from distillhub.errors import DistillhubError
from distillhub.fidelity.nasbench.table import TabularBenchmark

if TYPE_CHECKING:
    from distillhub.learners.spec import LearnerSpec

__all__ = ["STRATEGIES", "TPE", "Halving", "Ledger", "RandomSearch", "Screen", "Strategy", "Trajectory", "nearest"]


@dataclass
class Trajectory:
    """One replay of one strategy: at each PPO compute where its incumbent changed (and at its end), the rollouts
    spent so far, the incumbent's regret (%) and index. ``proxy_queries``: the proxy evaluations it made."""

    strategy: str
    replay: int
    rollouts: np.ndarray
    regret: np.ndarray
    arch: np.ndarray
    n_rollouts: int
    proxy_queries: int = 0

    @property
    def compute(self) -> np.ndarray:
        """PPO compute at each point, in full runs (rollouts / E)."""
        return self.rollouts / self.n_rollouts

    @property
    def total(self) -> float:
        """The PPO compute the strategy spent in all."""
        return float(self.rollouts[-1] / self.n_rollouts) if len(self.rollouts) else 0.0

    def regret_at(self, compute: np.ndarray | float) -> np.ndarray:
        """The incumbent's regret once ``compute`` full runs are spent (``inf``: no incumbent yet; past the
        strategy's end, its final incumbent's)."""
        c = np.atleast_1d(np.asarray(compute, dtype=np.float64))
        # the rollouts as integers: compute 1.0 is exactly E rollouts, whatever the float of c * E
        idx = np.searchsorted(self.rollouts, np.floor(c * self.n_rollouts + 1e-9), side="right") - 1
        return np.where(idx >= 0, self.regret[np.maximum(idx, 0)] if len(self.regret) else np.inf, np.inf)

    def compute_to(self, target: float) -> float:
        """The PPO compute at which the incumbent's regret first reached ``target`` % or less (``inf``: never)."""
        hit = np.flatnonzero(self.regret <= target)
        return float(self.rollouts[hit[0]] / self.n_rollouts) if len(hit) else math.inf


class Ledger:
    """The bookkeeping of one replay of one strategy: the seed each architecture's run is observed at
    (``seed_of``, drawn by the replay), the rollouts spent, and the incumbent. The incumbent is the architecture
    observed furthest into its run (most rollouts), the best observed return among those: a completed run beats
    any stopped one, and before any run completes, the leader of the furthest rung is the pick."""

    def __init__(self, bench: TabularBenchmark, seed_of: np.ndarray, filled: np.ndarray) -> None:
        self.bench, self.seed_of, self.filled = bench, seed_of, filled
        self.E = bench.n_rollouts
        self.regrets = bench.regret(np.arange(bench.n_archs))
        self.rollouts = 0
        self.proxy_queries = 0
        self._best: tuple[int, float] | None = None
        self._arch = -1
        self._points: list[tuple[int, float, int]] = []

    def curve(self, arch: int) -> np.ndarray:
        """The learning curve observed when ``arch`` is trained: its drawn seed's training return per rollout."""
        return self.filled[arch, self.seed_of[arch]]

    def score(self, arch: int) -> float:
        """The final score observed when ``arch`` is trained for the whole budget (its drawn seed's)."""
        return float(self.bench.scores[arch, self.seed_of[arch]])

    def spend(self, rollouts: int) -> None:
        self.rollouts += int(rollouts)

    def observe(self, arch: int, steps: int, value: float) -> None:
        """``arch`` has been seen ``value`` after ``steps`` rollouts of its run."""
        key = (int(steps), float(value))
        if self._best is None or key > self._best:
            self._best = key
            if arch != self._arch:
                self._arch = int(arch)
                self._points.append((self.rollouts, float(self.regrets[arch]), int(arch)))

    def full_run(self, arch: int) -> None:
        """One full PPO run of ``arch``: E rollouts spent, its final score observed."""
        self.spend(self.E)
        self.observe(arch, self.E, self.score(arch))

    def trajectory(self, strategy: str, replay: int) -> Trajectory:
        points: list[tuple[int, float, int]] = []
        for p in self._points:  # several changes at one compute (a step of trials run together): the last holds
            if points and points[-1][0] == p[0]:
                points[-1] = p
            else:
                points.append(p)
        if points and points[-1][0] != self.rollouts:  # where the strategy stopped, the same incumbent
            points.append((self.rollouts, points[-1][1], points[-1][2]))
        r = np.array([p[0] for p in points], dtype=np.int64)
        return Trajectory(strategy, replay, r, np.array([p[1] for p in points], dtype=np.float64),
                          np.array([p[2] for p in points], dtype=np.int64), self.E, self.proxy_queries)


class Strategy(Protocol):
    """What the replay relies on: a name, a one-line description and a run that spends compute through the
    ledger, drawing its own randomness from ``rng``."""

    @property
    def name(self) -> str: ...

    def describe(self, bench: TabularBenchmark) -> str: ...

    def run(self, bench: TabularBenchmark, ledger: Ledger, rng: np.random.Generator) -> None: ...


def proxy_order(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices from the proxy's best to its worst, ties in a random order; an architecture without a finite
    score (its learners diverged) last."""
    v = np.where(np.isfinite(values), values, -np.inf)
    return np.lexsort((rng.random(len(v)), -v))


@dataclass(frozen=True)
class RandomSearch:
    name: ClassVar[str] = "random"

    def describe(self, bench: TabularBenchmark) -> str:
        return "PPO-only random search: full PPO runs of the architectures in a random order"

    def run(self, bench: TabularBenchmark, ledger: Ledger, rng: np.random.Generator) -> None:
        for arch in rng.permutation(bench.n_archs):
            ledger.full_run(int(arch))


@dataclass(frozen=True)
class Screen:
    proxy: str = "one_step"
    top_m: int | None = None
    """PPO on the proxy's top m only; None: all of them in turn (the sweep over m = 1..N)."""
    name: ClassVar[str] = "screen"

    def describe(self, bench: TabularBenchmark) -> str:
        m = f"its top {self.top_m}" if self.top_m else "its top m (m = 1..N, in the proxy's order)"
        return f"screening of all {bench.n_archs} architectures by `{self.proxy}`, then full PPO runs of {m}"

    def run(self, bench: TabularBenchmark, ledger: Ledger, rng: np.random.Generator) -> None:
        ledger.proxy_queries = bench.n_archs
        for arch in proxy_order(bench.proxy(self.proxy), rng)[: self.top_m or bench.n_archs]:
            ledger.full_run(int(arch))


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise DistillhubError('the sha, asha, hyperband and tpe strategies need Optuna: pip install "distillhub[nas]" '
                              "(random and screen do not)") from None
    return optuna


@contextlib.contextmanager
def _quiet(optuna: Any) -> Iterator[None]:
    """Optuna without its line per trial and its experimental-feature warnings, its verbosity restored after."""
    before = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(before)


@dataclass(frozen=True)
class Halving:
    kind: str = "asha"
    """``sha`` (all trials advanced together), ``asha`` (one after another, SuccessiveHalvingPruner) or
    ``hyperband`` (one after another, HyperbandPruner)."""
    eta: int = 3
    """Reduction factor: a rung keeps the top 1/eta."""
    min_rollouts: int | None = None
    """Rollouts to the first rung; None: E // eta**3 (at least 1), so that a full run is about four rungs up."""
    KINDS: ClassVar[tuple[str, ...]] = ("sha", "asha", "hyperband")

    @property
    def name(self) -> str:
        return self.kind

    def first_rung(self, bench: TabularBenchmark) -> int:
        return self.min_rollouts or max(1, bench.n_rollouts // self.eta**3)

    def describe(self, bench: TabularBenchmark) -> str:
        r = self.first_rung(bench)
        rungs = [r * self.eta**k for k in range(64) if r * self.eta**k < bench.n_rollouts]
        how = {"sha": "Optuna's SuccessiveHalvingPruner, all trials advanced rollout by rollout together",
               "asha": "Optuna's SuccessiveHalvingPruner, trials one after another",
               "hyperband": f"Optuna's HyperbandPruner (max resource {bench.n_rollouts}), trials one after another"}
        return (f"successive halving on the PPO curves ({how[self.kind]}; eta {self.eta}, rungs at "
                f"{', '.join(map(str, rungs)) or 'none'} of {bench.n_rollouts} rollouts)")

    def run(self, bench: TabularBenchmark, ledger: Ledger, rng: np.random.Generator) -> None:
        optuna = _optuna()
        n, E = bench.n_archs, bench.n_rollouts
        seed = int(rng.integers(2**31))
        with _quiet(optuna):
            if self.kind == "hyperband":
                pruner = optuna.pruners.HyperbandPruner(min_resource=self.first_rung(bench), max_resource=E,
                                                        reduction_factor=self.eta)
            else:
                pruner = optuna.pruners.SuccessiveHalvingPruner(min_resource=self.first_rung(bench),
                                                                reduction_factor=self.eta)
            # a fixed study name: Hyperband assigns trials to brackets by hashing it with the trial number
            study = optuna.create_study(direction="maximize", study_name=f"nasbench-{self.kind}-{seed}", pruner=pruner,
                                        sampler=optuna.samplers.RandomSampler(seed=seed))
            for arch in rng.permutation(n):
                study.enqueue_trial({"arch": int(arch)})
            choices = list(range(n))
            if self.kind == "sha":
                self._together(study, ledger, choices, optuna)
                return
            for _ in range(n):
                trial = study.ask()
                arch = trial.suggest_categorical("arch", choices)
                curve = ledger.curve(arch)
                for step in range(1, E + 1):
                    ledger.spend(1)
                    trial.report(float(curve[step - 1]), step)
                    if step == E:
                        ledger.observe(arch, E, ledger.score(arch))
                        study.tell(trial, ledger.score(arch))
                    else:
                        ledger.observe(arch, step, float(curve[step - 1]))
                        if trial.should_prune():
                            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                            break

    @staticmethod
    def _together(study: Any, ledger: Ledger, choices: list[int], optuna: Any) -> None:
        """Every trial started at once and advanced one rollout at a time, the survivors of each step asking the
        pruner in their (random) order."""
        E = ledger.E
        live = []
        for _ in choices:
            trial = study.ask()
            live.append((trial, trial.suggest_categorical("arch", choices)))
        for step in range(1, E + 1):
            for trial, arch in live:
                ledger.spend(1)
                trial.report(float(ledger.curve(arch)[step - 1]), step)
            for trial, arch in live:  # the step's returns are all in before the incumbent is picked
                ledger.observe(arch, step, ledger.score(arch) if step == E else float(ledger.curve(arch)[step - 1]))
            if step == E:
                for trial, arch in live:
                    study.tell(trial, ledger.score(arch))
                return
            kept = []
            for trial, arch in live:
                if trial.should_prune():
                    study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                else:
                    kept.append((trial, arch))
            live = kept


def nearest(space_dims: dict[str, Any], family: str, specs: list[LearnerSpec], suggestion: LearnerSpec,
            rng: np.random.Generator) -> int:
    """The table's architecture nearest to ``suggestion``: the sum over the space's fields of a distance in
    [0, 1] each (a range: the gap over its width, on the log scale for a log range; a choice: 0 if equal, else
    1); ``h`` and ``act`` count 0 between two 0-layer nets (they have neither) and 1 between a 0-layer net and a
    deeper one. Ties go to one of the nearest at random."""
    from distillhub.learners.space import Range

    d = np.zeros(len(specs))
    shallow = np.array([s.L == 0 for s in specs]) if family == "mlp" else np.zeros(len(specs), dtype=bool)
    s_shallow = family == "mlp" and suggestion.L == 0
    for key, dim in space_dims.items():
        a = getattr(suggestion, key)
        values = [getattr(s, key) for s in specs]
        if isinstance(dim, Range):
            f = math.log if dim.log and dim.low > 0 else (lambda v: float(v))
            width = f(dim.high) - f(dim.low)
            gap = np.array([abs(f(v) - f(a)) if v is not None and a is not None else 1.0 for v in values])
            part = gap / width if width > 0 else np.zeros(len(specs))
        else:
            part = np.array([0.0 if v == a else 1.0 for v in values])
        if family == "mlp" and key in ("h", "act"):
            part = np.where(shallow & s_shallow, 0.0, np.where(shallow != s_shallow, 1.0, part))
        d += np.minimum(part, 1.0)
    best = np.flatnonzero(np.isclose(d, d.min(), rtol=0, atol=1e-12))
    return int(best[rng.integers(len(best))] if len(best) > 1 else best[0])


@dataclass(frozen=True)
class TPE:
    proxy: str = "one_step"
    queries: int | None = None
    """Proxy queries (TPE trials); None: N / 2 (at least 1)."""
    top_m: int | None = None
    """PPO on the top m of the queried architectures by the proxy; None: all of them in turn."""
    startup: int = 10
    """TPE's random trials before it models (``n_startup_trials``), at most the queries."""
    name: ClassVar[str] = "tpe"
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def n_queries(self, bench: TabularBenchmark) -> int:
        return self.queries or max(1, bench.n_archs // 2)

    def describe(self, bench: TabularBenchmark) -> str:
        m = f"its top {self.top_m}" if self.top_m else "its top m (m = 1.., in the proxy's order)"
        return (f"Optuna TPE (multivariate, {min(self.startup, self.n_queries(bench))} random start-up trials) on "
                f"`{self.proxy}` over the space's fields for {self.n_queries(bench)} proxy queries, each suggestion "
                "mapped to the nearest architecture of the table (the least sum over the fields of a distance in "
                "[0, 1]: a range's gap over its width, on the log scale for a log range such as h; a choice's 0 if "
                "equal, else 1; ties at random), then full PPO runs of the queried ones, " + m)

    def run(self, bench: TabularBenchmark, ledger: Ledger, rng: np.random.Generator) -> None:
        from distillhub.learners.space import load_space
        from distillhub.learners.spec import LearnerSpec

        optuna = _optuna()
        if "specs" not in self._cache:  # parsed once per strategy object, not once per replay
            self._cache["space"] = load_space(bench.space)
            self._cache["specs"] = [LearnerSpec.parse(s) for s in bench.specs]
        space, specs = self._cache["space"], self._cache["specs"]
        values = bench.proxy(self.proxy)
        finite = values[np.isfinite(values)]
        told = np.where(np.isfinite(values), values, (finite.min() - 1.0) if len(finite) else 0.0)
        queries = self.n_queries(bench)
        seed = int(rng.integers(2**31))
        queried: list[int] = []
        with _quiet(optuna):
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, group=True,
                                                 n_startup_trials=min(self.startup, queries))
            study = optuna.create_study(direction="maximize", sampler=sampler, study_name=f"nasbench-tpe-{seed}")
            for _ in range(queries):
                trial = study.ask()
                arch = nearest(space.dims, space.family, specs, space.suggest(trial), rng)
                study.tell(trial, float(told[arch]))
                if arch not in queried:
                    queried.append(arch)
        ledger.proxy_queries = queries
        order = np.array(queried)[proxy_order(values[queried], rng)]
        for arch in order[: self.top_m or len(order)]:
            ledger.full_run(int(arch))


STRATEGIES: dict[str, str] = {
    "random": "PPO-only random search",
    "sha": "successive halving on the PPO curves (Optuna's SuccessiveHalvingPruner, trials together)",
    "asha": "asynchronous successive halving (Optuna's SuccessiveHalvingPruner, trials one after another)",
    "hyperband": "Hyperband (Optuna's HyperbandPruner)",
    "screen": "one-step screening of all architectures by a proxy, then PPO on the top m",
    "tpe": "Optuna TPE on the proxy, then PPO on its top m",
}
"""The strategies by name, as ``--strategies`` takes them."""
