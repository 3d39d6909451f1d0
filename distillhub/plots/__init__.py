"""Pictures: a dataset's instances and labels, the evaluator's tables, and runs' learning curves.

Every function builds a :class:`matplotlib.figure.Figure` with an Agg canvas attached and returns
it; nothing here imports ``pyplot`` or calls ``matplotlib.use``, so plotting never changes a
user's backend, open figures or rc settings, and works headless. Colours are colour-blind safe:
the Okabe-Ito palette for categories, viridis for magnitudes, ColorBrewer's RdBu/PuOr for signed
values. Sizes are in pixels at README width (800 px), and :func:`save_figure` writes exactly the
figure's size (no tight bounding box), so a caller knows the picture it gets.

By subject: :mod:`~distillhub.plots.base` (figures, palette, saving), :mod:`~distillhub.plots.datasets`,
:mod:`~distillhub.plots.previews`, :mod:`~distillhub.plots.tables`, :mod:`~distillhub.plots.curves`,
:mod:`~distillhub.plots.search`.
The package draws what it is given: it sits below the task families, which call it.
"""

from __future__ import annotations

from distillhub.artifact import PREVIEW_FILE
from distillhub.plots.base import OKABE_ITO, check_png_path, figure_pixels, save_figure
from distillhub.plots.curves import curves_figure
from distillhub.plots.datasets import dataset_figure, flat_figure, mujoco_observation_names
from distillhub.plots.previews import add_preview, card_text_with_preview, write_preview
from distillhub.plots.search import regret_figure
from distillhub.plots.tables import fidelity_figure, table_figure, table_plot_from_results, write_table_plot

__all__ = [
    "OKABE_ITO",
    "PREVIEW_FILE",
    "add_preview",
    "card_text_with_preview",
    "check_png_path",
    "curves_figure",
    "dataset_figure",
    "fidelity_figure",
    "figure_pixels",
    "flat_figure",
    "mujoco_observation_names",
    "regret_figure",
    "save_figure",
    "table_figure",
    "table_plot_from_results",
    "write_preview",
    "write_table_plot",
]
