"""Search replays: regret against PPO compute, one line (the median over replays) and band (25-75%) per strategy."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from distillhub.plots.base import FONT, OKABE_ITO, WIDTH_IN, new_figure, style_axes, wrap_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["regret_figure"]


def regret_figure(series: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], *,
                  target: float | None = None, title: str = "") -> Figure:
    """``series``: strategy -> (PPO compute, median regret %, 25% and 75% regret %), each a 1-D array over the
    same compute points; a point without an incumbent (``inf``) is left out. Log-x compute, a dotted line at
    ``target``."""
    fig = new_figure(WIDTH_IN, 4.8)
    ax = fig.add_subplot()
    styles = ("-", "--", "-.", ":")
    for k, (name, (x, med, lo, hi)) in enumerate(series.items()):
        colour, ls = OKABE_ITO[k % len(OKABE_ITO)], styles[(k // len(OKABE_ITO)) % len(styles)]
        m = np.where(np.isfinite(med), med, np.nan)
        band_lo, band_hi = np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)
        ax.fill_between(x, band_lo, band_hi, color=colour, alpha=0.18, lw=0, step="post")
        ax.step(x, m, ls, where="post", color=colour, lw=1.4, label=name)
    ax.set_xscale("log")
    if target is not None:
        ax.axhline(target, color="0.35", lw=0.8, ls=":", label=f"regret {target:g}%")
    ax.set_xlabel("PPO compute (full PPO runs: one architecture, one seed, the whole budget)", fontsize=FONT)
    ax.set_ylabel("regret of the incumbent (%)", fontsize=FONT)
    ax.set_ylim(bottom=-3)  # a strategy at regret 0 stays visible above the axis
    style_axes(ax, grid_axis="both")
    ax.legend(fontsize=FONT - 1, frameon=False, loc="upper right")
    if title:
        fig.suptitle(wrap_text(title, 110), fontsize=FONT + 1)
    return fig
