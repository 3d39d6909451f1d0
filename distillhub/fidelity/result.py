"""A fidelity study's result: its tables, summary, notes, picture and files (:class:`FidelityResult`), where the
one-step score mis-ranks, and a dataset card's ``fidelity`` block built from it."""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from distillhub.card import format_fidelity_block as format_card_block
from distillhub.fidelity.groundtruth import GT_PROTOCOL
from distillhub.fidelity.metrics import (
    METRICS,
    binned_spearman,
)
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.settings import METRIC_LABELS, NOT_PROXIES, PROXIES, TARGETS, FidelitySettings
from distillhub.learners.space import SearchSpace

__all__ = ["FidelityResult", "fidelity_card_block", "format_card_block", "groups_markdown"]

@dataclass
class FidelityResult:
    """A study's outcome: ``metrics`` (one row per proxy, target and metric, with a 95% interval) and ``archs``
    (one row per architecture: its spec and fields, every proxy's score and the ground truth per seed, for both
    targets: ``gt_*`` the return at the budget, ``gt_auc_*`` the learning-curve area)."""

    dataset: str
    task: str
    settings: FidelitySettings
    ppo: PPOConfig
    space: SearchSpace
    metrics: pd.DataFrame
    archs: pd.DataFrame
    seconds: dict[str, float] = field(default_factory=dict)
    protocol: str = GT_PROTOCOL
    """How the ground truth was trained: ``batched-ppo-v1`` (N-D cart-pole) or ``ppo-run-v1`` (one PPORun each)."""
    random_agent: float = float("nan")
    """The uniform random agent's mean return on the task (``evaluate_random``), the floor of the ground truth."""
    draws: int | None = None
    """With a parameter budget: how many draws of the space it took to find the architectures."""

    # ------------------------------------------------------------------ lookups
    def _row(self, key: str, metric: str = "spearman", target: str = "return"):
        m = self.metrics
        hit = m[(m["key"] == key) & (m["metric"] == metric) & (m["target"] == target)]
        return hit.iloc[0] if len(hit) else None

    def ceiling(self, target: str = "return") -> float:
        """The noise ceiling's Spearman rho for ``target`` (NaN: one seed, none measured)."""
        r = self._row("noise_ceiling", target=target)
        return float(r.value) if r is not None else float("nan")

    def trusted(self) -> bool:
        """Whether the ground truth is worth ranking against: its noise ceiling (return) is measured and at
        least ``settings.min_ceiling``."""
        c = self.ceiling()
        return math.isfinite(c) and c >= self.settings.min_ceiling

    def best_proxy(self, target: str = "return", *, baselines: bool = True) -> tuple[str, float]:
        """The proxy (its key) with the highest Spearman rho on ``target``, and that rho (the noise ceiling is no
        proxy; ``baselines=False`` leaves out the parameter count, FLOPs, synflow and the random dataset, so that
        only the dataset's own proxies compete); ``("", nan)`` if no rho is defined."""
        m = self.metrics
        rows = m[(m["metric"] == "spearman") & (m["target"] == target) & ~m["key"].isin(NOT_PROXIES)]
        if not baselines:
            rows = rows[~rows["key"].isin(BASELINES)]
        rows = rows[np.isfinite(rows["value"].to_numpy(dtype=np.float64))]
        if not len(rows):
            return "", float("nan")
        best = rows.loc[rows["value"].idxmax()]
        return str(best.key), float(best.value)

    def label(self, key: str) -> str:
        """A proxy's label in the tables (the k-step and horizon ones with their settings)."""
        s = self.settings
        if key == "k_step":
            return f"{s.k_steps}-step score"
        if key == "long_horizon":
            return f"one-step, {s.horizon:,}-step episodes"
        if key == "small_step":
            return f"one-step, inner lr x{s.small_step:g}"
        return PROXIES[key]

    # ------------------------------------------------------------------ tables
    def table(self) -> pd.DataFrame:
        """Proxies x metrics, each cell ``value [low, high]``, the rows of the return at the budget first, then
        those of the learning-curve area, told apart by the ``target`` column."""
        def cell(r) -> str:
            if not math.isfinite(r.value):
                return "—"
            digits = 1 if r.metric.endswith("_pct") else 2
            ci = f" [{r.ci_low:.{digits}f}, {r.ci_high:.{digits}f}]" if math.isfinite(r.ci_low) else ""
            return f"{r.value:.{digits}f}{ci}"

        m = self.metrics.assign(cell=[cell(r) for r in self.metrics.itertuples()])
        wide = m.pivot(index=["target", "key"], columns="metric", values="cell")
        order = [(t, k) for t in TARGETS for k in PROXIES if (t, k) in wide.index]
        wide = wide.loc[order, [c for c in METRICS if c in wide.columns]]
        wide.columns = [METRIC_LABELS[c] for c in wide.columns]
        wide.insert(0, "target", [TARGETS[t] for t, _ in order])
        wide.index = [self.label(k) for _, k in order]
        wide.index.name, wide.columns.name = None, None
        return wide

    def truth_summary(self) -> pd.DataFrame:
        """The ground truth's own quality, one row per target: the spread of the architectures' truths (min,
        median, max), the random agent's return, the share of architectures above it, and the noise ceiling."""
        rows = []
        for target, label in TARGETS.items():
            v = self.archs["gt_mean" if target == "return" else "gt_auc_mean"].to_numpy(dtype=np.float64)
            v = v[np.isfinite(v)]
            rows.append({"target": label, "min": float(v.min()) if len(v) else float("nan"),
                         "median": float(np.median(v)) if len(v) else float("nan"),
                         "max": float(v.max()) if len(v) else float("nan"), "random agent": self.random_agent,
                         "share above random": float((v > self.random_agent).mean()) if len(v) else float("nan"),
                         "noise ceiling": self.ceiling(target)})
        return pd.DataFrame(rows)

    def bins_table(self, target: str = "return") -> pd.DataFrame:
        """Spearman's rho of every proxy within each parameter-count bin (columns: the bins with their ranges and
        sizes, then their size-weighted mean), for ``target``."""
        a = self.archs
        truth = a["gt_mean" if target == "return" else "gt_auc_mean"].to_numpy(dtype=np.float64)
        labels = a["size_bin"].to_numpy()
        names = {}
        for b in sorted(set(labels.tolist())):
            counts = a.loc[labels == b, "n_params"]
            names[b] = f"bin {b + 1}: {int(counts.min()):,}-{int(counts.max()):,} params (n={len(counts)})"
        rows = {}
        for key in [k for k in PROXIES if k in a.columns and k not in NOT_PROXIES]:
            mean, within = binned_spearman(finite_values(a[key].to_numpy(dtype=np.float64)), truth, labels)
            rows[self.label(key)] = {**{names[b]: within[b] for b in names}, "weighted mean": mean}
        return pd.DataFrame.from_dict(rows, orient="index")

    def groups(self, proxy: str = "one_step") -> pd.DataFrame:
        """Where ``proxy`` (a column of ``archs``: ``one_step``, ``n_params``, ...) mis-ranks, by architecture
        group (:func:`distillhub.fidelity.metrics.group_ranking`): per depth, width band, activation,
        init and output gain, the mean truth and proxy, the rank shift and the rho within the group."""
        from distillhub.fidelity.metrics import group_ranking

        return group_ranking(self.archs, proxy=proxy)

    def groups_markdown(self) -> str:
        """The sections after the table: the ground truth's quality (:meth:`truth_summary`), rho within
        parameter-count bins (:meth:`bins_table`), and where the one-step score mis-ranks by architecture group
        (:func:`groups_markdown`)."""
        truth = self.truth_summary().to_markdown(index=False, floatfmt=".2f")
        bins = self.bins_table().map(lambda v: f"{v:.2f}" if math.isfinite(v) else "—").to_markdown()
        return ("## The ground truth\n\nThe spread of the architectures' truths, the uniform random agent's return on "
                "the task, the share of architectures above it, and the noise ceiling (Spearman between halves of the "
                f"seeds); below {self.settings.min_ceiling:g} the ground truth is too noisy to rank.\n\n{truth}\n\n"
                "## Rho within parameter-count bins (return at budget)\n\n"
                f"Architectures cut into {self.settings.bins} bins by the quantiles of log params; in each, Spearman's "
                "rho of the proxy against the return (— where a bin has fewer than 3 architectures or a constant "
                f"score).\n\n{bins}\n\n" + groups_markdown(self.archs))

    # ------------------------------------------------------------------ text
    def _what(self) -> str:
        s = self.settings
        within = f" within {s.param_budget.describe()} parameters" if s.param_budget else ""
        return (f"PPO ({s.ppo_steps:,} steps x {s.seeds} seed{'s' * (s.seeds != 1)}) on {s.n_archs} architectures of "
                f"`{self.space.name}`{within}")

    def summary(self) -> str:
        """The title line: dataset, space, sizes and the one-step score's rho, unless the ground truth is too
        noisy to rank (noise ceiling below ``min_ceiling``), which it then says instead."""
        c, floor = self.ceiling(), self.settings.min_ceiling
        if math.isfinite(c) and c < floor:
            return (f"{self.dataset}: ground truth too noisy to rank (noise ceiling {c:.2f} < {floor:g}): "
                    f"{self._what()}; the Spearman rho in its table are not results")
        rho = self._row("one_step")
        ci = f" [{rho.ci_low:.2f}, {rho.ci_high:.2f}]" if math.isfinite(rho.ci_low) else ""
        text = (f"{self.dataset}: one-step score vs {self._what()}: Spearman rho = {rho.value:.2f}{ci}"
                + (f" (noise ceiling {c:.2f})" if math.isfinite(c) else " (noise ceiling unmeasured: one seed)"))
        key, best = self.best_proxy()
        if key and key != "one_step":
            text += f"; best: {self.label(key)} {best:.2f}"
        return text

    def notes(self) -> list[str]:
        s, p = self.settings, self.ppo
        t = self.truth_summary().iloc[0]
        out = [
            (f"Ground truth: PPO on {self.task} ({self.protocol}: `distillhub rl`'s algorithm, {p.n_envs} envs x "
             f"{p.n_steps} steps a rollout, {p.policy_epochs} epochs, minibatch {p.minibatch}, lr {p.lr:g}), "
             f"{s.ppo_steps:,} environment steps per policy, seeds 0..{s.seeds - 1}, each policy scored over "
             f"{s.gt_episodes} episodes with sampled actions; an architecture's truth is the mean over its seeds. "
             "Second target: the learning-curve area, the mean over rollouts of the PPO training return."),
            (f"Ground-truth spread (return at budget): {t['min']:.1f} to {t['max']:.1f}, median {t['median']:.1f}; "
             f"{100 * t['share above random']:.0f}% of the architectures above the random agent ({t['random agent']:.1f}); "
             + (f"noise ceiling {t['noise ceiling']:.2f}" if math.isfinite(t["noise ceiling"]) else "no noise ceiling (one seed)")
             + (f", below {s.min_ceiling:g}: too noisy to rank." if math.isfinite(t["noise ceiling"])
                and t["noise ceiling"] < s.min_ceiling else ".")),
        ]
        if s.param_budget:
            n = self.archs["n_params"]
            out.append(f"Parameter-matched space: the first {s.n_archs} distinct architectures of `{self.space.name}`'s "
                       f"seed stream (seed {s.space_seed}) with {s.param_budget.describe()} parameters on {self.task} "
                       f"({self.draws:,} draws); their counts {int(n.min()):,} to {int(n.max()):,}.")
        out += [
            (f"One-step score: {s.learners} learners x {s.episodes} episodes per architecture (seed {s.seed}), "
             "trained one SGD step on the dataset (`distillhub eval DATASET --dist SPEC`)."),
            "Proxies beside it, the same learners and episodes: " + "; ".join(self._proxy_notes()) + ".",
            ("Baselines on the same architectures: parameter count, FLOPs, synflow (data-free, float64, 3 inits), "
             "and the one-step score of a random dataset of the same shape and inner lr."),
            (f"Size controls: partial rho | params is Spearman's rho with the parameter count held fixed (the partial "
             f"correlation of the ranks); rho in size bins is the size-weighted mean of rho within {s.bins} bins of log "
             "params. An architecture whose learners diverged (no finite score) ranks last by that proxy."),
            (f"Intervals: 95% percentile bootstrap over architectures ({s.bootstrap} resamples). Noise ceiling: the "
             "same metrics between the mean of one half of the seeds and the other half, averaged over splits."),
            ("regret@1 %: the share of the best true return lost by taking the proxy's favourite "
             "(100 - top-1 % of best)."),
        ]
        return out

    def _proxy_notes(self) -> list[str]:
        s, cols = self.settings, set(self.archs.columns)
        out = []
        if "lr_calibrated" in cols:
            out.append(f"inner lr calibrated: the best one-step score over the dataset's inner lr times "
                       f"{', '.join(f'{m:g}' for m in s.lr_grid)} ({len(s.lr_grid)}x the one-step cost)")
        if "small_step" in cols:
            out.append(f"small inner lr: the one-step score with the dataset's inner lr times {s.small_step:g} (the "
                       "first step's direction without its size)")
        if "k_step" in cols:
            out.append(f"{s.k_steps}-step score: {s.k_steps} SGD steps on the dataset with its inner lr")
        if "long_horizon" in cols:
            out.append(f"longer episodes: the one-step score with episodes capped at {s.horizon:,} steps")
        out.append("two free combinations: the mean of the ranks by one-step score and by parameter count, and the "
                   "size bin first with the one-step score ranking each bin")
        return out

    def figure(self):
        from distillhub.plots import fidelity_figure

        s = self.settings
        return fidelity_figure(self.archs, title=f"{self.dataset}: one-step score vs PPO return ({s.ppo_steps:,} steps x "
                                                 f"{s.seeds} seeds), space `{self.space.name}`")

    def write(self, out_dir: str | os.PathLike, name: str = "fidelity") -> list[Path]:
        """``NAME.md`` (notes and the table), ``NAME.csv`` and ``NAME.json`` (the metrics' rows, the same shape as
        ``distillhub table`` writes for a fidelity definition), ``NAME-archs.csv`` (every architecture's scores),
        ``NAME-settings.json`` (the summary, the study's settings and its seconds) and ``NAME.png`` (the scatter)."""
        from distillhub.plots import save_figure

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        md = (f"# {self.summary()}\n\n" + "".join(f"- {n}\n" for n in self.notes()) + "\n" + self.table().to_markdown()
              + "\n\n" + self.groups_markdown())
        paths = [out / f"{name}.md", out / f"{name}.csv", out / f"{name}.json", out / f"{name}-archs.csv"]
        paths[0].write_text(md)
        paths[1].write_text(self.metrics.to_csv(index=False))
        paths[2].write_text(json.dumps(json.loads(self.metrics.to_json(orient="records")), indent=2) + "\n")
        paths[3].write_text(self.archs.to_csv(index=False))
        paths.append(out / f"{name}-settings.json")
        paths[4].write_text(json.dumps(self.settings_record(), indent=2) + "\n")
        paths.append(save_figure(self.figure(), out / f"{name}.png"))
        return paths

    def settings_record(self) -> dict[str, Any]:
        """What ``NAME-settings.json`` holds: the one-line summary, the settings, the ground truth's quality and
        the study's seconds."""
        truth = json.loads(self.truth_summary().to_json(orient="records"))
        return {"summary": self.summary(), "settings": self.settings_dict(), "ground_truth": truth,
                "seconds": self.seconds}

    def settings_dict(self) -> dict[str, Any]:
        return {"dataset": self.dataset, "task": self.task, **asdict(self.settings), "space_definition": self.space.to_dict(),
                "ppo": self.ppo.to_dict(), "protocol": self.protocol, "space_draws": self.draws}


def finite_values(v: np.ndarray) -> np.ndarray:
    """A proxy's scores for ranking: an architecture without a finite score (its learners diverged) below all."""
    return np.where(np.isfinite(v), v, -np.inf)


BASELINES = ("n_params", "flops", "synflow", "random_data")
"""The study's baselines: what a proxy of the dataset must beat, never its best proxy on a card."""


def fidelity_card_block(result: FidelityResult, *, study: str | None = None) -> dict[str, Any]:
    """The ``fidelity`` block of a dataset card from a study of it: which study, its ground truth (protocol, task,
    budget, seeds, spread, share above random, noise ceiling and whether it is worth ranking against), the
    one-step score's Spearman rho with its 95% interval, its partial rho controlling for the parameter count, its
    top-k numbers, and the best proxy of the study. Plain data (numbers rounded to 3 digits, NaN as None), ready
    for the card's YAML front matter; ``study`` names it (default: the dataset, space and sizes)."""
    s = result.settings

    def num(v: Any) -> float | None:
        v = float(v)
        return round(v, 3) if math.isfinite(v) else None

    def metric(name: str, key: str = "one_step") -> float | None:
        r = result._row(key, name)
        return None if r is None else num(r.value)

    rho = result._row("one_step")
    t = result.truth_summary().set_index("target")
    ret = t.loc[TARGETS["return"]]
    # the best of the dataset's own proxies, on the return, or on the curve area where only that is worth ranking
    target = "return" if result.trusted() or not result.ceiling("auc") >= s.min_ceiling else "auc"
    best, best_rho = result.best_proxy(target, baselines=False)
    block: dict[str, Any] = {
        "study": study or f"{result.dataset} on `{result.space.name}`, {s.n_archs} architectures",
        "space": result.space.name,
        "n_archs": s.n_archs,
        "param_budget": None if s.param_budget is None else {"target": s.param_budget.target,
                                                              "tolerance": s.param_budget.tolerance},
        "ground_truth": {
            "protocol": result.protocol, "task": result.task, "ppo_steps": s.ppo_steps, "seeds": s.seeds,
            "episodes": s.gt_episodes, "return": {"min": num(ret["min"]), "median": num(ret["median"]),
                                                  "max": num(ret["max"])},
            "random_agent": num(result.random_agent), "share_above_random": num(ret["share above random"]),
            "noise_ceiling": num(result.ceiling()), "noise_ceiling_auc": num(result.ceiling("auc")),
            "min_ceiling": s.min_ceiling, "trusted": result.trusted(),
        },
        "spearman": {"value": num(rho.value), "ci": [num(rho.ci_low), num(rho.ci_high)]},
        "partial_spearman": metric("partial_spearman"),
        "spearman_binned": metric("spearman_binned"),
        "spearman_auc": None if result._row("one_step", target="auc") is None
        else num(result._row("one_step", target="auc").value),
        "top_k": {"spearman_top5": metric("spearman_top5"), "spearman_top10": metric("spearman_top10"),
                  "spearman_top20": metric("spearman_top20"), "top1_pct_of_best": metric("top1_pct_of_best")},
        "best_proxy": {"name": result.label(best) if best else None, "key": best or None, "spearman": num(best_rho),
                       "partial_spearman": (None if not best or result._row(best, "partial_spearman", target) is None
                                            else num(result._row(best, "partial_spearman", target).value)),
                       "target": TARGETS[target]},
    }
    return block


def groups_markdown(archs: pd.DataFrame) -> str:
    """Where the one-step score of a study's ``archs`` (its ``-archs.csv``) mis-ranks, as a Markdown section:
    :func:`distillhub.fidelity.metrics.group_ranking`'s rows, the largest rank shifts first; for the return at the
    budget, and again for the learning-curve area where ``archs`` holds it (``gt_auc_mean``)."""
    from distillhub.fidelity.metrics import group_ranking

    def section(truth: str, what: str, heading: str) -> str:
        g = group_ranking(archs, truth=truth).sort_values("rank_shift", ascending=False, key=lambda c: c.abs())
        g = g.assign(group=[f"{f} = {v}" for f, v in zip(g.field, g.value, strict=True)])
        table = g[["group", "n", "truth_mean", "proxy_mean", "rank_shift", "spearman_within"]].rename(columns={
            "truth_mean": f"mean RL {what}", "proxy_mean": "mean one-step score",
            "rank_shift": "rank shift (one-step - RL percentile)", "spearman_within": "rho within"})
        return (f"## {heading}\n\n"
                "Rank shift: the group's mean percentile rank by the one-step score minus its rank by RL "
                "(+0.30: the one-step score puts it 30 points above where RL puts it, over-rated; negative: "
                "under-rated). Largest shifts first.\n\n"
                + table.to_markdown(index=False, floatfmt=".2f") + "\n")

    out = section("gt_mean", "return", "Where the one-step score mis-ranks, by architecture group")
    if "gt_auc_mean" in archs.columns and archs["gt_auc_mean"].notna().any():
        out += "\n" + section("gt_auc_mean", "curve area", "The same against the learning-curve area")
    return out
