"""Training curves: runs' training return and evaluation score against (meta-)epoch and wall time."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from distillhub.errors import RunNotFoundError
from distillhub.plots.base import FONT, OKABE_ITO, WIDTH_IN, new_figure, style_axes, wrap_text

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["curves_figure"]


def _read_curves(run: Path) -> tuple[str, pd.DataFrame]:
    import pandas as pd

    csv = run if run.suffix == ".csv" else run / "curves.csv"
    if not csv.is_file():
        what = "does not exist" if not run.exists() else f"has no {csv.name}"
        raise RunNotFoundError(f"{run} {what}: name a run folder (distillhub distill/rl --out) holding curves.csv",
                               path=str(run))
    try:
        df = pd.read_csv(csv)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise RunNotFoundError(f"{csv} is not a readable curves file ({exc.__class__.__name__})",
                               path=str(csv)) from None
    step = "meta_epoch" if "meta_epoch" in df.columns else "epoch"
    missing = [c for c in (step, "seconds") if c not in df.columns]
    if missing or not len(df):
        raise RunNotFoundError(f"{csv} has no {' or '.join(missing) or 'rows'}: not a distillhub curves file",
                               path=str(csv))
    label = (run.parent.name if run.suffix == ".csv" else run.name) or str(run)
    return label, df.rename(columns={step: "epoch"})


def curves_figure(runs: Sequence[str | os.PathLike] | Iterable[str | os.PathLike], *, title: str | None = None) -> Figure:
    """Training return and evaluation score of several runs, against (meta-)epoch and wall seconds,
    read from each run folder's ``curves.csv`` (seeds or ladder levels side by side)."""
    data = [_read_curves(Path(r)) for r in runs]
    if not data:
        raise RunNotFoundError("name at least one run folder", path=None)
    labels = [lab for lab, _ in data]
    if len(set(labels)) < len(labels):  # same folder names under different parents: say which
        labels = [str(Path(r)) for r in runs]
    fig = new_figure(WIDTH_IN, 5.6 + 0.2 * math.ceil(len(data) / 3))
    axes = fig.subplots(2, 2, sharex="col")
    styles = ("-", "--", ":", "-.")
    for k, (_, df) in enumerate(data):
        colour, ls = OKABE_ITO[k % len(OKABE_ITO)], styles[(k // len(OKABE_ITO)) % len(styles)]
        for row, key in enumerate(("train_return", "eval_score")):
            if key not in df.columns:
                continue
            pts = df[["epoch", "seconds", key]].dropna()
            for col, xkey in enumerate(("epoch", "seconds")):
                axes[row][col].plot(pts[xkey], pts[key], ls, color=colour, lw=1.2,
                                    marker="o" if key == "eval_score" else None, ms=3)
    for row, key in enumerate(("training return", "evaluation score")):
        for col, xlabel in enumerate(("(meta-)epoch", "wall time (s)")):
            ax = axes[row][col]
            style_axes(ax, grid_axis="both")
            if not any(len(ln.get_xdata()) for ln in ax.lines):
                ax.text(0.5, 0.5, f"no {key} in these runs", ha="center", va="center", transform=ax.transAxes,
                        fontsize=FONT, color="0.4")
                ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(key, fontsize=FONT)
            if row == 1:
                ax.set_xlabel(xlabel, fontsize=FONT)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=OKABE_ITO[k % len(OKABE_ITO)], ls=styles[(k // len(OKABE_ITO)) % len(styles)],
                      lw=1.2, label=name) for k, name in enumerate(labels)]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(data)), fontsize=FONT - 1,
               frameon=False)
    fig.suptitle(wrap_text(title or f"{len(data)} run(s): " + ", ".join(labels), 110), fontsize=FONT + 1)
    return fig
