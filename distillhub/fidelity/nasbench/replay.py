"""Replays of search strategies on a tabular benchmark: regret against PPO compute, over replay seeds.

:func:`replay` runs each strategy (:mod:`.strategies`) ``replays`` times. Replay ``k`` draws, per architecture,
which seed's run a strategy observes when it trains it (the same draw for every strategy: common random numbers,
so that strategies differ by what they do, not by their luck), and each strategy's own randomness (its order, its
sampler's seed) from ``SeedSequence(seed, spawn_key=(k, ...))``: the same seed gives the same replays, bit for bit.

PPO compute: one full PPO run (one architecture, one seed, the whole budget) is 1.0, and a run stopped early
counts its share of rollouts. Proxy compute (screening, TPE's queries) is reported beside it, in the study's own
seconds where the study recorded them, never mixed into it. Regret is :data:`~.table.REGRET`.
"""

from __future__ import annotations

import math
import os
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from distillhub.errors import DistillhubTypeError, InvalidArgumentError, UnknownNameError, did_you_mean
from distillhub.fidelity.nasbench.strategies import (
    STRATEGIES,
    TPE,
    Halving,
    Ledger,
    RandomSearch,
    Screen,
    Strategy,
    Trajectory,
)
from distillhub.fidelity.nasbench.table import REGRET, TabularBenchmark, proxy_cost

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["DEFAULT_STRATEGIES", "ReplayResult", "ReplaySettings", "make_strategies", "replay"]

DEFAULT_STRATEGIES = ("random", "sha", "asha", "hyperband", "screen", "tpe")
LEVELS = (0.25, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)


@dataclass
class ReplaySettings:
    """How strategies are replayed (``distillhub nasbench replay --help`` lists these)."""

    replays: int = 20
    """Replay seeds: each draws which seed's run a strategy observes for each architecture, and its own order."""
    seed: int = 0
    """Base seed of the replays (replay k uses SeedSequence(seed, spawn_key=(k, ...)))."""
    proxy: str = "one_step"
    """The proxy `screen` and `tpe` rank by: any proxy column of the benchmark (one_step, lr_calibrated, k_step,
    n_params, synflow, ...)."""
    top_m: tuple[int, ...] = ()
    """Values of m for the table of `screen` and `tpe` with PPO on their top m (the curves sweep every m)."""
    queries: int | None = None
    """`tpe`'s proxy queries (default N / 2)."""
    eta: int = 3
    """Successive halving's reduction factor (`sha`, `asha`, `hyperband`)."""
    min_rollouts: int | None = None
    """Rollouts to successive halving's first rung (default E / eta^3, at least 1)."""
    target: float = 5.0
    """The regret (%) whose PPO compute to reach is reported."""
    objective: str = "return"
    """What an architecture's result is: ``return`` (the final score at the budget) or ``auc`` (the area under its
    learning curve: how fast it learns); regret and the incumbent use it."""
    levels: tuple[float, ...] = ()
    """PPO compute levels of the regret table (default 0.25, 0.5, 1, 2, 5, 10, 20, 50, ... up to N, and N)."""

    def check(self, bench: TabularBenchmark, *, proxy: bool = True) -> None:
        """One line for each setting out of range for ``bench`` (``proxy``: the proxy too, which only `screen`
        and `tpe` use)."""
        n, e = bench.n_archs, bench.n_rollouts

        def whole(v: Any) -> bool:
            return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

        if not whole(self.replays) or self.replays < 1:
            raise InvalidArgumentError(f"replays must be an integer >= 1, got {self.replays!r}", argument="replays")
        if not whole(self.seed) or self.seed < 0:
            raise InvalidArgumentError(f"the replay seed must be an integer >= 0, got {self.seed!r}", argument="seed")
        if proxy:
            bench.proxy(self.proxy)  # an unknown proxy: one line naming the known ones
        bad = [m for m in self.top_m if not whole(m) or not 1 <= m <= n]
        if bad:
            raise InvalidArgumentError(f"top m must be between 1 and the benchmark's {n} architectures, got "
                                       f"{', '.join(map(str, bad))}", argument="top_m")
        if self.queries is not None and (not whole(self.queries) or self.queries < 1):
            raise InvalidArgumentError(f"tpe's proxy queries must be an integer >= 1, got {self.queries!r}",
                                       argument="queries")
        if not whole(self.eta) or self.eta < 2:
            raise InvalidArgumentError(f"the reduction factor eta must be an integer >= 2, got {self.eta!r}",
                                       argument="eta")
        if self.min_rollouts is not None and (not whole(self.min_rollouts) or not 1 <= self.min_rollouts <= e):
            raise InvalidArgumentError(f"the first rung must be between 1 and the benchmark's {e} rollouts, got "
                                       f"{self.min_rollouts!r}", argument="min_rollouts")
        if not (isinstance(self.target, (int, float)) and math.isfinite(self.target) and self.target >= 0):
            raise InvalidArgumentError(f"the target regret must be a number >= 0, got {self.target!r}",
                                       argument="target")
        if any(not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0) for c in self.levels):
            raise InvalidArgumentError("compute levels must be positive numbers of full PPO runs", argument="levels")

    def compute_levels(self, bench: TabularBenchmark) -> list[float]:
        if self.levels:
            return sorted({float(c) for c in self.levels})
        n = float(bench.n_archs)
        return sorted({float(c) for c in LEVELS if c < n} | {n})


def make_strategies(names: Sequence[str | Strategy], settings: ReplaySettings) -> list[Strategy]:
    """Strategy objects for ``names`` (``random``, ``sha``, ``asha``, ``hyperband``, ``screen``, ``tpe``; a
    strategy object passes through), with ``settings``' proxy, queries and successive-halving parameters."""
    out: list[Strategy] = []
    for item in names:
        if not isinstance(item, str):
            out.append(item)
            continue
        key = item.strip().lower()
        if key == "random":
            out.append(RandomSearch())
        elif key in Halving.KINDS:
            out.append(Halving(key, eta=settings.eta, min_rollouts=settings.min_rollouts))
        elif key == "screen":
            out.append(Screen(settings.proxy))
        elif key == "tpe":
            out.append(TPE(settings.proxy, queries=settings.queries))
        else:
            raise UnknownNameError("strategy", item, STRATEGIES)
    names_seen = [s.name for s in out]
    repeated = sorted({n for n in names_seen if names_seen.count(n) > 1})
    if repeated:
        raise InvalidArgumentError(f"strategy {', '.join(repeated)} named twice: name each once", argument="strategies")
    if not out:
        raise InvalidArgumentError(f"name at least one strategy ({', '.join(STRATEGIES)})", argument="strategies")
    return out


def replay(bench: TabularBenchmark, strategies: Sequence[str | Strategy] | None = None,
           settings: ReplaySettings | None = None, **overrides: Any) -> ReplayResult:
    """Replay ``strategies`` (default: all six) on ``bench``; ``overrides`` replace fields of ``settings``
    (``replays=5, proxy="lr_calibrated"``). Deterministic: the same settings give the same trajectories."""
    if not isinstance(bench, TabularBenchmark):
        raise DistillhubTypeError(f"replay takes a TabularBenchmark (load_benchmark(DIR)), got {type(bench).__name__}",
                                  argument="bench")
    names = [f.name for f in fields(ReplaySettings)]
    for key in overrides:
        if key not in names:
            raise DistillhubTypeError(f"unknown replay setting `{key}`{did_you_mean(key, names)}; the settings are "
                                      f"{', '.join(names)}", argument=key)
    settings = replace(settings or ReplaySettings(), **overrides)
    if isinstance(settings.top_m, int):
        settings = replace(settings, top_m=(settings.top_m,))
    if isinstance(strategies, str):
        strategies = [s for s in strategies.split(",") if s.strip()]
    chosen = make_strategies(list(strategies) if strategies is not None else list(DEFAULT_STRATEGIES), settings)
    settings.check(bench, proxy=any(isinstance(s, (Screen, TPE)) for s in chosen))
    bench = bench.for_objective(settings.objective)
    bench.regret(0)  # regret undefined (nothing beats the random agent): one line before any replay
    filled = bench.filled_curves()
    trajectories = []
    for k in range(settings.replays):
        draw = np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=(k, 0)))
        seed_of = draw.integers(bench.n_seeds, size=bench.n_archs)
        for strategy in chosen:
            rng = np.random.default_rng(np.random.SeedSequence(settings.seed,
                                                               spawn_key=(k, 1, zlib.crc32(strategy.name.encode()))))
            ledger = Ledger(bench, seed_of, filled)
            strategy.run(bench, ledger, rng)
            trajectories.append(ledger.trajectory(strategy.name, k))
    return ReplayResult(bench, settings, {s.name: s.describe(bench) for s in chosen}, trajectories)


def _quartiles(values: np.ndarray) -> np.ndarray:
    """Median, 25% and 75% over axis 0, ``inf`` (no incumbent yet) ranking above every regret: a quantile that
    falls on a replay without an incumbent is ``inf``."""
    big = np.where(np.isfinite(values), values, 1e300)
    q = np.quantile(big, [0.5, 0.25, 0.75], axis=0)
    return np.where(q >= 1e299, np.inf, q)


def _cell(med: float, lo: float, hi: float, digits: int = 1) -> str:
    if not math.isfinite(med):
        return "—"
    band = f"{lo:.{digits}f}, {hi:.{digits}f}" if math.isfinite(hi) else f"{lo:.{digits}f}, —"
    return f"{med:.{digits}f} [{band}]"


@dataclass
class ReplayResult:
    """The trajectories of every strategy in every replay, and the tables, notes and picture made of them."""

    benchmark: TabularBenchmark
    settings: ReplaySettings
    strategies: dict[str, str]
    """name -> what it does, for the notes."""
    trajectories: list[Trajectory] = field(default_factory=list)

    def of(self, strategy: str) -> list[Trajectory]:
        """The trajectories of ``strategy``, one per replay, in replay order."""
        if strategy not in self.strategies:
            raise UnknownNameError("strategy in this replay", strategy, self.strategies)
        return [t for t in self.trajectories if t.strategy == strategy]

    def regret_at(self, strategy: str, compute: np.ndarray | float) -> np.ndarray:
        """[replays, len(compute)]: the incumbent's regret (%) once ``compute`` PPO runs are spent."""
        c = np.atleast_1d(np.asarray(compute, dtype=np.float64))
        return np.stack([t.regret_at(c) for t in self.of(strategy)])

    # ------------------------------------------------------------------ tables
    def table(self) -> pd.DataFrame:
        """One row per strategy and compute level: the median and the 25-75% band of regret over replays, and
        how many replays have an incumbent by then."""
        import pandas as pd

        levels = self.settings.compute_levels(self.benchmark)
        rows = []
        for name in self.strategies:
            values = self.regret_at(name, np.array(levels))
            med, lo, hi = _quartiles(values)
            for i, c in enumerate(levels):
                rows.append({"strategy": name, "ppo_compute": c, "regret_median": med[i], "regret_q25": lo[i],
                             "regret_q75": hi[i], "replays": len(values),
                             "with_incumbent": int(np.isfinite(values[:, i]).sum())})
        return pd.DataFrame(rows)

    def wide_table(self) -> pd.DataFrame:
        """Strategies x compute levels, each cell ``median [25%, 75%]`` of regret (%)."""
        import pandas as pd

        t = self.table()
        cols = {c: f"{c:g}" for c in self.settings.compute_levels(self.benchmark)}
        wide = pd.DataFrame(index=list(self.strategies), columns=list(cols.values()), dtype=object)
        for r in t.itertuples():
            wide.loc[r.strategy, cols[r.ppo_compute]] = _cell(r.regret_median, r.regret_q25, r.regret_q75)
        wide.index.name = "strategy \\ PPO compute"
        return wide

    def _proxy_compute(self, name: str, trajs: list[Trajectory]) -> tuple[float | None, str]:
        """(seconds, text) of the proxy compute a strategy used: none, or the study's seconds for its queries."""
        queries = int(np.median([t.proxy_queries for t in trajs])) if trajs else 0
        if not queries:
            return 0.0, "none"
        b = self.benchmark
        total = proxy_cost(b, self.settings.proxy)
        if total is None:
            return None, f"{queries} queries of `{self.settings.proxy}`; seconds not recorded"
        seconds = total * queries / b.n_archs
        per_run = float(np.mean(b.seconds))
        runs = f" (about {seconds / per_run:.3g} PPO runs' seconds)" if per_run > 0 else ""
        return seconds, f"{queries} queries of `{self.settings.proxy}`: {seconds:.1f} s{runs}"

    def reach(self) -> pd.DataFrame:
        """One row per strategy: the PPO compute to reach regret <= ``target`` % (median and band over replays,
        ``inf`` where not reached, and in how many replays it was), the PPO compute spent in all, the final
        regret, and the proxy compute (queries and the study's seconds for them, where recorded)."""
        import pandas as pd

        rows = []
        target = self.settings.target
        for name in self.strategies:
            trajs = self.of(name)
            to = np.array([t.compute_to(target) for t in trajs])
            med, lo, hi = _quartiles(to[:, None])[:, 0]
            finals = np.array([t.regret[-1] if len(t.regret) else np.inf for t in trajs])
            seconds, text = self._proxy_compute(name, trajs)
            rows.append({"strategy": name, "target_regret": target, "compute_to_target_median": med,
                         "compute_to_target_q25": lo, "compute_to_target_q75": hi,
                         "replays_reaching": int(np.isfinite(to).sum()), "replays": len(trajs),
                         "ppo_compute_spent_median": float(np.median([t.total for t in trajs])),
                         "final_regret_median": float(_quartiles(finals[:, None])[0, 0]),
                         "proxy_queries": int(np.median([t.proxy_queries for t in trajs])),
                         "proxy_seconds": seconds, "proxy_compute": text})
        return pd.DataFrame(rows)

    def top_m(self) -> pd.DataFrame:
        """For ``screen`` and ``tpe`` and each m of ``settings.top_m``: the regret after PPO on the top m (median
        and band), and the PPO runs that took (fewer than m where TPE queried fewer architectures)."""
        import pandas as pd

        rows = []
        for name in (s for s in ("screen", "tpe") if s in self.strategies):
            trajs = self.of(name)
            for m in self.settings.top_m:
                values = self.regret_at(name, float(m))
                med, lo, hi = _quartiles(values)[:, 0]
                rows.append({"strategy": name, "m": m, "regret_median": med, "regret_q25": lo, "regret_q75": hi,
                             "ppo_runs_median": float(np.median([min(m, t.total) for t in trajs]))})
        return pd.DataFrame(rows, columns=["strategy", "m", "regret_median", "regret_q25", "regret_q75",
                                           "ppo_runs_median"])

    def trajectories_frame(self) -> pd.DataFrame:
        """Every trajectory point: strategy, replay, rollouts, PPO compute, the incumbent's regret, index and spec."""
        import pandas as pd

        rows = [{"strategy": t.strategy, "replay": t.replay, "rollouts": int(r), "ppo_compute": r / t.n_rollouts,
                 "regret": float(g), "arch": int(a), "spec": self.benchmark.specs[int(a)]}
                for t in self.trajectories for r, g, a in zip(t.rollouts, t.regret, t.arch, strict=True)]
        return pd.DataFrame(rows, columns=["strategy", "replay", "rollouts", "ppo_compute", "regret", "arch", "spec"])

    # ------------------------------------------------------------------ text
    def title(self) -> str:
        return (f"Search on {self.benchmark.name}: regret against PPO compute, {self.settings.replays} replays "
                f"(screening and TPE by `{self.settings.proxy}`)")

    def notes(self) -> list[str]:
        b, s = self.benchmark, self.settings
        return [
            f"Benchmark: {b.summary()}.",
            f"Regret: {REGRET}." + ("" if b.objective == "return" else " Here each run's result is the area under its "
                                     "learning curve (the mean training return over its rollouts), not its final "
                                     "return: `--objective auc`."),
            (f"PPO compute: 1.0 is one full PPO run ({b.ppo_steps:,} environment steps, {b.n_rollouts} rollouts) of "
             "one architecture with one seed; a run stopped early counts its share of rollouts. Proxy compute "
             "(screening, TPE's queries) is no PPO compute: it is reported beside it, in the study's seconds."),
            *(f"`{name}`: {text}." for name, text in self.strategies.items()),
            (f"Replays: {s.replays}, seed {s.seed}; each draws per architecture which of its {b.n_seeds} seeds' run a "
             "strategy observes (the same draw for all strategies), and each strategy's own order. The incumbent is "
             "the architecture observed furthest into its run, the best observed return among those (a completed "
             "run beats a stopped one). Learning-curve rollouts where no episode ended read as the last return "
             "before, those before any episode ended as the random agent's return."),
            "Cells: median [25%, 75%] over the replays; — where half the replays or more have no incumbent yet.",
        ]

    def markdown(self) -> str:
        reach = self.reach()
        target = self.settings.target
        lines = []
        for r in reach.itertuples():
            cell = (_cell(r.compute_to_target_median, r.compute_to_target_q25, r.compute_to_target_q75, 2)
                    if math.isfinite(r.compute_to_target_median) else "not reached")
            lines.append({"strategy": r.strategy, f"PPO compute to regret <= {target:g}%": cell,
                          "replays reaching it": f"{r.replays_reaching} of {r.replays}",
                          "PPO compute spent": f"{r.ppo_compute_spent_median:.2f}",
                          "final regret %": f"{r.final_regret_median:.1f}", "proxy compute": r.proxy_compute})
        import pandas as pd

        text = (f"# {self.title()}\n\n" + "".join(f"- {n}\n" for n in self.notes())
                + "\n## Regret (%) at PPO compute (full runs)\n\n" + self.wide_table().to_markdown() + "\n\n"
                + f"## PPO compute to reach regret <= {target:g}%\n\n"
                + pd.DataFrame(lines).to_markdown(index=False) + "\n")
        top = self.top_m()
        if len(top):
            top = top.assign(regret=[_cell(r.regret_median, r.regret_q25, r.regret_q75) for r in top.itertuples()])
            text += ("\n## PPO on the top m\n\nRegret (%) after full PPO runs of the proxy's top m, median [25%, 75%]; "
                     "`tpe` trains at most the architectures it queried.\n\n"
                     + top[["strategy", "m", "regret", "ppo_runs_median"]].rename(
                         columns={"ppo_runs_median": "PPO runs (median)"}).to_markdown(index=False) + "\n")
        return text

    def figure(self) -> Figure:
        from distillhub.plots import regret_figure

        b = self.benchmark
        top = max((t.total for t in self.trajectories), default=float(b.n_archs))
        grid = np.unique(np.concatenate([np.geomspace(1.0 / b.n_rollouts, max(top, 1.0), 400),
                                         self.settings.compute_levels(b)]))
        series = {}
        for name in self.strategies:
            med, lo, hi = _quartiles(self.regret_at(name, grid))
            series[name] = (grid, med, lo, hi)
        return regret_figure(series, target=self.settings.target,
                             title=f"{b.name}: regret vs PPO compute, median and 25-75% over {self.settings.replays} "
                             f"replays (screen/tpe by {self.settings.proxy})")

    def write(self, prefix: str | os.PathLike) -> list[Path]:
        """``PREFIX.md`` (notes and tables), ``PREFIX.csv`` (regret at each compute level), ``PREFIX-reach.csv``
        (compute to the target regret, per strategy), ``PREFIX-top-m.csv`` (with ``top_m``),
        ``PREFIX-trajectories.csv`` (every point of every replay) and ``PREFIX.png`` (the curves)."""
        from distillhub.plots import save_figure

        base = Path(prefix)
        base.parent.mkdir(parents=True, exist_ok=True)

        def path(suffix: str) -> Path:
            return base.with_name(base.name + suffix)

        texts = {".md": self.markdown(), ".csv": self.table().to_csv(index=False),
                 "-reach.csv": self.reach().to_csv(index=False),
                 "-trajectories.csv": self.trajectories_frame().to_csv(index=False)}
        if self.settings.top_m:
            texts["-top-m.csv"] = self.top_m().to_csv(index=False)
        paths = []
        for suffix, text in texts.items():
            path(suffix).write_text(text)
            paths.append(path(suffix))
        paths.append(save_figure(self.figure(), path(".png")))
        return paths
