"""The tables' pictures: heatmaps (Tables 1 and 5), grouped bars (comparisons such as Table 4) and a
fidelity study's scatter of one-step score against ground truth."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from distillhub.errors import RunNotFoundError
from distillhub.plots.base import FONT, OKABE_ITO, WIDTH_IN, new_figure, save_figure, style_axes, wrap_text

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["fidelity_figure", "table_figure", "table_plot_from_results", "write_table_plot"]


def _heatmap(long: pd.DataFrame, *, index: str, columns: str, title: str, index_fmt=str, columns_fmt=str) -> Figure:
    rows = list(dict.fromkeys(long[index]))
    cols = list(dict.fromkeys(long[columns]))
    mean = np.full((len(rows), len(cols)), np.nan)
    std = np.full_like(mean, np.nan)
    for r in long.itertuples(index=False):
        i, j = rows.index(getattr(r, index)), cols.index(getattr(r, columns))
        mean[i, j] = float(r.mean)
        s = getattr(r, "std", None)
        std[i, j] = np.nan if _missing(s) else float(s)  # type: ignore[arg-type]  # _missing(None) is True
    fig = new_figure(WIDTH_IN, min(9.0, 1.3 + 0.5 * len(rows)))
    ax = fig.add_subplot()
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    lo, hi = float(np.nanmin(mean)), float(np.nanmax(mean))
    im = ax.imshow(mean, cmap=cmap, vmin=lo, vmax=hi if hi > lo else lo + 1, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            if np.isnan(mean[i, j]):
                continue
            rgba = cmap((mean[i, j] - lo) / ((hi - lo) or 1))
            light = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] > 0.5
            text = f"{mean[i, j]:.0f}" if abs(mean[i, j]) >= 100 else f"{mean[i, j]:.1f}"
            if not np.isnan(std[i, j]) and len(cols) <= 8:
                text += f"\n± {std[i, j]:.0f}" if abs(std[i, j]) >= 10 else f"\n± {std[i, j]:.1f}"
            ax.text(j, i, text, ha="center", va="center", fontsize=FONT - 1, color="black" if light else "white")
    ax.set_xticks(range(len(cols)), [columns_fmt(c) for c in cols], fontsize=FONT)
    ax.set_yticks(range(len(rows)), [index_fmt(r) for r in rows], fontsize=FONT)
    ax.xaxis.tick_top()
    fig.colorbar(im, ax=ax, label="mean score across learners", pad=0.01).ax.tick_params(labelsize=FONT - 1)
    fig.suptitle(wrap_text(title, 95), fontsize=FONT + 1)
    return fig


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _grouped_bars(long: pd.DataFrame, *, index: str, columns: str, title: str,
                  order: Sequence[str] | None = None) -> Figure:
    """One small panel per row (its own scale: MuJoCo returns span five orders of magnitude), one bar
    per column with its std; the colour of a column is the same in every panel, and quoted paper
    numbers (a column named ``paper...``) are hatched."""
    rows = list(dict.fromkeys(long[index]))
    present = list(dict.fromkeys(long[columns]))
    cols = [c for c in (order or ()) if c in present] + [c for c in present if c not in (order or ())]
    def ours_of(c) -> str | None:
        """The column a paper column (``X (paper)``) quotes the paper beside: ``X``, or ``X (...)`` (Table 2's
        ``l = 0 (paper)`` beside ``l = 0 (full)``); None for any other column."""
        text = str(c)
        if not text.endswith(" (paper)"):
            return None
        base = text.removesuffix(" (paper)")
        return next((str(o) for o in cols if str(o) == base or (str(o).startswith(f"{base} (") and o != c)), None)

    colour: dict = {}
    for c in cols:  # a paper column takes the colour of the column it stands beside, hatched
        base = ours_of(c)
        colour[c] = colour[base] if base in colour else OKABE_ITO[len(set(colour.values())) % len(OKABE_ITO)]
    hatch = {c: "//" if str(c).lower().startswith("paper") or str(c).endswith(" (paper)") else None for c in cols}
    ncols = 4 if len(rows) > 6 else min(3, len(rows))
    nrows = math.ceil(len(rows) / ncols)
    fig = new_figure(WIDTH_IN, 1.2 + 2.0 * nrows + 0.18 * math.ceil(len(cols) / 3))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for k, label in enumerate(rows):
        ax = axes[k // ncols][k % ncols]
        sub = long[long[index] == label]
        here = [c for c in cols if (sub[columns] == c).any()]
        for j, c in enumerate(here):
            r = sub[sub[columns] == c].iloc[0]
            s = r.get("std")
            err = float(s) if not _missing(s) else None
            ax.bar(j, float(r["mean"]), 0.75, color=colour[c], yerr=err, capsize=2, hatch=hatch[c],
                   edgecolor="white" if hatch[c] else None, error_kw={"lw": 0.8, "ecolor": "black"})
        ax.axhline(0, color="black", lw=0.6)
        ax.set_xticks([])
        ax.set_title(wrap_text(str(label), 34), fontsize=FONT)
        style_axes(ax)
    for k in range(len(rows), nrows * ncols):
        axes[k // ncols][k % ncols].axis("off")
    from matplotlib.patches import Patch

    fig.legend(handles=[Patch(facecolor=colour[c], hatch=hatch[c], edgecolor="white" if hatch[c] else colour[c],
                              label=str(c)) for c in cols], loc="outside lower center",
               ncols=min(4 if sum(len(str(c)) for c in cols) < 110 else 2, len(cols)), fontsize=FONT - 1,
               frameon=False)
    fig.suptitle(wrap_text(title + " (bars: mean, whiskers: ± std across learners)", 95), fontsize=FONT + 1)
    return fig


def table_figure(long: pd.DataFrame, *, kind: str, title: str = "", order: Sequence[str] | None = None) -> Figure | None:
    """The picture of an evaluator table from its long rows (the CSV/JSON rows), or None where the
    numbers read better than a picture (the random-agent column, the cost table).

    An architecture grid (rows with ``L`` and ``h``) is a heatmap of L x h; a ``table`` (datasets x
    distributions, Table 1) a heatmap; a ``comparison`` (Tables 2 and 4) grouped bars per row, its
    columns in ``order`` where given (the definition's ``columns``), else in order of appearance.
    """
    if kind == "fidelity" and long is not None and "archs" in long.attrs:
        return fidelity_figure(long.attrs["archs"], title=title)
    if long is None or not len(long) or "mean" not in long.columns:
        return None
    long = long[long["mean"].notna()]
    if not len(long):
        return None
    if {"L", "h"} <= set(long.columns) and long["L"].notna().all():
        return _heatmap(long, index="L", columns="h", title=title, index_fmt=lambda v: f"L={int(v)}",
                        columns_fmt=lambda v: f"h={int(v)}")
    if not {"dataset", "distribution"} <= set(long.columns):
        return None
    if kind == "table":
        return _heatmap(long, index="dataset", columns="distribution", title=title)
    if kind == "comparison":
        return _grouped_bars(long, index="dataset", columns="distribution", title=title, order=order)
    return None


def write_table_plot(exp, long: pd.DataFrame, out_dir: str | os.PathLike) -> Path | None:
    """``out_dir/NAME.png`` beside the table's .md/.csv/.json, where the table has a picture."""
    fig = table_figure(long, kind=exp.kind, title=exp.title, order=getattr(exp, "columns", None))
    return None if fig is None else save_figure(fig, Path(out_dir) / f"{exp.name}.png")


def table_plot_from_results(exp, out_dir: str | os.PathLike) -> Path | None:
    """Re-draw ``out_dir/NAME.png`` from the saved ``NAME.csv`` (no evaluation is run)."""
    import pandas as pd

    csv = Path(out_dir) / f"{exp.name}.csv"
    if not csv.is_file():
        raise RunNotFoundError(f"no saved results at {csv}: run `distillhub table {exp.path}` first",
                               path=str(csv))
    long = pd.read_csv(csv)
    archs = Path(out_dir) / f"{exp.name}-archs.csv"
    if exp.kind == "fidelity" and archs.is_file():
        long.attrs["archs"] = pd.read_csv(archs)
    return write_table_plot(exp, long, out_dir)


def fidelity_figure(archs: pd.DataFrame, *, x: str = "one_step", y: str = "gt_mean", title: str = "") -> Figure:
    """A fidelity study's scatter: each architecture's proxy score (``x``, the one-step score) against
    its RL return (``y``, the mean over PPO seeds, whiskers their spread across seeds), coloured by depth
    ``L`` (Okabe-Ito; by activation where the space has one shape, as ``nature-cnn``), with Spearman's rho
    in the title (``title`` goes above it)."""
    from scipy import stats as sstats

    fig = new_figure(WIDTH_IN, 5.2)
    ax = fig.add_subplot()
    by_depth = bool(archs["L"].notna().any())  # a CNN space (alpha_a's one shape) has no depth: colour by activation
    groups: list[tuple[int, str, pd.DataFrame]] = []  # (colour, label, rows): one colour per depth in every study
    if by_depth:
        for L in sorted(int(v) for v in archs["L"].dropna().unique()):
            groups.append((L, f"L = {L}" + (" (linear)" if L == 0 else ""), archs[archs["L"] == L]))
    else:
        acts = archs["act"].fillna("").astype(str)
        groups = [(i, a, archs[acts == a]) for i, a in enumerate(sorted(acts.unique()))]
    for colour, label, sub in groups:
        err = sub["gt_std"] if "gt_std" in sub.columns else None
        ax.errorbar(sub[x], sub[y], yerr=err, fmt="o", ms=4, color=OKABE_ITO[colour % len(OKABE_ITO)], alpha=0.85,
                    elinewidth=0.6, capsize=0, label=label)
    rho = sstats.spearmanr(archs[x], archs[y]).statistic if len(archs) > 2 else float("nan")
    ax.set_xlabel({"one_step": "one-step score (mean over learners)"}.get(x, x), fontsize=FONT)
    ax.set_ylabel("RL return after PPO (mean over seeds; whiskers: std)" if y == "gt_mean" else y, fontsize=FONT)
    style_axes(ax, grid_axis="both")
    ax.legend(title="hidden layers" if by_depth else "activation", fontsize=FONT - 1, title_fontsize=FONT - 1,
              frameon=False, loc="best")
    head = f"Spearman rho = {rho:.2f} over {len(archs)} architectures"
    fig.suptitle((wrap_text(title, 110) + "\n" if title else "") + head, fontsize=FONT + 1)
    return fig
