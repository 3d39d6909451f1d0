"""What every picture shares: a Figure with its own Agg canvas, the palette and font size, axes styling,
and writing a figure to exactly its pixel size."""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from distillhub.errors import OutputPathError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["DPI", "FONT", "OKABE_ITO", "WIDTH_IN", "check_png_path", "figure_pixels", "new_figure", "save_figure",
           "softmax", "style_axes", "wrap_text"]


OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#56B4E9", "#CC79A7", "#F0E442", "#000000")


WIDTH_IN, DPI = 8.0, 100  # 800 px wide: GitHub and the Hub show a README image at about this width


FONT = 9


def new_figure(width: float, height: float, *, dpi: int = DPI) -> Figure:
    """A new figure on its own Agg canvas (the backend is chosen here, for this figure only)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def check_png_path(path: str | os.PathLike) -> Path:
    """``path`` if a PNG can be written there, else :class:`OutputPathError` saying why.

    The folder must exist and be writable: a typo in ``-o`` should not silently create folders, and
    a read-only folder (no write bit, even for root) is refused with one line naming it.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        what = "is not a folder" if parent.exists() else "does not exist"
        raise OutputPathError(f"cannot write {path}: the folder {parent} {what}", path=str(path))
    if path.is_dir():
        raise OutputPathError(f"cannot write {path}: it is a folder; name a file such as {path / 'plot.png'}",
                              path=str(path))
    if not os.access(parent, os.W_OK) or not stat.S_IMODE(parent.stat().st_mode) & 0o222:
        raise OutputPathError(f"cannot write {path}: the folder {parent} is read-only", path=str(path))
    if path.suffix.lower() != ".png":
        raise OutputPathError(f"cannot write {path}: pictures are written as PNG; name a .png file", path=str(path))
    return path


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` as PNG at exactly its size (``figsize * dpi`` pixels, see :func:`figure_pixels`),
    atomically, where :func:`check_png_path` allows."""
    path = check_png_path(path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".png", dir=parent)
    except OSError as exc:
        raise OutputPathError(f"cannot write {path}: {exc.strerror or exc}", path=str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", dpi=fig.dpi, metadata={"Software": None})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputPathError(f"cannot write {path}: {exc.strerror or exc}", path=str(path)) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def figure_pixels(fig: Figure) -> tuple[int, int]:
    """(width, height) in pixels of what :func:`save_figure` writes."""
    w, h = fig.get_size_inches()
    return round(w * fig.dpi), round(h * fig.dpi)


def style_axes(ax, *, grid_axis: str | None = "y") -> None:
    ax.tick_params(labelsize=FONT - 1)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if grid_axis:
        ax.grid(axis=grid_axis, alpha=0.3, lw=0.6)
        ax.set_axisbelow(True)


def softmax(y: np.ndarray) -> np.ndarray:
    z = np.exp(y - y.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def wrap_text(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text
