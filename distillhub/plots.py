"""Pictures: a dataset's instances and labels, the evaluator's tables, and runs' learning curves.

Every function builds a :class:`matplotlib.figure.Figure` with an Agg canvas attached and returns
it; nothing here imports ``pyplot`` or calls ``matplotlib.use``, so plotting never changes a
user's backend, open figures or rc settings, and works headless. Colours are colour-blind safe:
the Okabe-Ito palette for categories, viridis for magnitudes, ColorBrewer's RdBu/PuOr for signed
values. Sizes are in pixels at README width (800 px), and :func:`save_figure` writes exactly the
figure's size (no tight bounding box), so a caller knows the picture it gets.
"""

from __future__ import annotations

import math
import os
import re
import stat
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from distillhub.errors import OutputPathError, RunNotFoundError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from distillhub.dataset import Dataset

__all__ = [
    "OKABE_ITO",
    "PREVIEW_FILE",
    "add_preview",
    "atari_action_names",
    "card_text_with_preview",
    "check_output",
    "curves_figure",
    "dataset_figure",
    "fidelity_figure",
    "figure_pixels",
    "mujoco_observation_names",
    "save_figure",
    "table_figure",
    "table_plot_from_results",
    "write_dataset_plot",
    "write_preview",
    "write_table_plot",
]

# Okabe & Ito (2008), reordered so the first colours are the most distinct on white
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#56B4E9", "#CC79A7", "#F0E442", "#000000")
PREVIEW_FILE = "preview.png"
PREVIEW_ALT = "preview: the dataset's instances and their labels"
WIDTH_IN, DPI = 8.0, 100  # 800 px wide: GitHub and the Hub show a README image at about this width
_FONT = 9


def _figure(width: float, height: float, *, dpi: int = DPI) -> Figure:
    """A new figure on its own Agg canvas (the backend is chosen here, for this figure only)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def check_output(path: str | os.PathLike) -> Path:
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
    atomically, where :func:`check_output` allows."""
    path = check_output(path)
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


# ============================================================================================ datasets
def dataset_figure(ds: Dataset, *, max_instances: int | None = None) -> Figure:
    """A picture of a dataset: each instance ``x`` beside its label ``y``, per task family.

    - cart-pole: the state as bars grouped per degree of freedom, the label as action probabilities
      (softmax of ``y``), as in the paper's Figure 3;
    - Atari: the 4 stacked frames, the encoded features when the dataset ships an encoder, and the
      action probabilities over the game's action names;
    - MuJoCo and other continuous control: the (normalised) states as a heatmap and the action means
      with the shared std;
    - other discrete-action tasks (the gym family): the states and the action probabilities as heatmaps.

    ``max_instances`` caps the instances drawn (default 8 for cart-pole, 6 for Atari, all 64 of a
    MuJoCo set up to 128); the title says when some are left out.
    """
    return ds.task.impl.figure(ds, max_instances)


def write_dataset_plot(ref: str | os.PathLike, output: str | os.PathLike | None = None, *,
                       max_instances: int | None = None) -> tuple[Path, tuple[int, int], Dataset]:
    """Load ``ref`` (a name, pulled on first use, or a dataset folder), draw it with
    :func:`dataset_figure` and write ``output`` (default ``./NAME.png``); returns the path, its pixel
    size and the dataset drawn."""
    from distillhub.registry import load_dataset

    if output is not None:
        check_output(output)  # before anything is pulled or drawn
    ds = load_dataset(ref)
    fig = dataset_figure(ds, max_instances=max_instances)
    path = save_figure(fig, output if output is not None else f"{ds.name.replace('/', '-')}.png")
    return path, figure_pixels(fig), ds


def _softmax(y: np.ndarray) -> np.ndarray:
    z = np.exp(y - y.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def _shown(ds: Dataset, cap: int) -> tuple[int, str]:
    n = min(ds.k, cap)
    return n, (f" (first {n} of {ds.k} shown)" if n < ds.k else "")


def _title(ds: Dataset, extra: str = "") -> str:
    return f"{ds.name}: k = {ds.k}, inner lr {float(ds.inner_lr):.4g}{extra}"


def _style(ax, *, grid_axis: str | None = "y") -> None:
    ax.tick_params(labelsize=_FONT - 1)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    if grid_axis:
        ax.grid(axis=grid_axis, alpha=0.3, lw=0.6)
        ax.set_axisbelow(True)


CARTPOLE_VARS = ("$x$", r"$\dot{x}$", r"$\theta$", r"$\dot{\theta}$")


def _cartpole_figure(ds: Dataset, cap: int) -> Figure:
    dims = int(ds.task.env_kwargs["dims"])
    n, note = _shown(ds, cap)
    x = ds.x[:n].numpy().reshape(n, dims, 4)
    probs = _softmax(ds.y[:n].numpy())
    fig = _figure(WIDTH_IN, 0.9 + 1.25 * n)
    axes = fig.subplots(n, 2, squeeze=False, sharex="col", gridspec_kw={"width_ratios": [3, 2]})
    lim = float(np.abs(x).max()) * 1.1 or 1.0
    width = 0.8 / 4
    groups = np.arange(dims)
    for i in range(n):
        ax_s, ax_a = axes[i]
        for v in range(4):
            ax_s.bar(groups + (v - 1.5) * width, x[i, :, v], width, color=OKABE_ITO[v], label=CARTPOLE_VARS[v])
        ax_s.axhline(0, color="black", lw=0.6)
        ax_s.set_ylim(-lim, lim)
        ax_s.set_ylabel(f"instance {i}", fontsize=_FONT)
        _style(ax_s)
        # actions 2j and 2j+1 push axis j with -F and +F
        pos = np.array([j + s * 0.2 for j in range(dims) for s in (-1, 1)])
        ax_a.bar(pos, probs[i], 0.38, color=[OKABE_ITO[4], OKABE_ITO[5]] * dims)
        ax_a.set_ylim(0, 1)
        best = int(probs[i].argmax())
        ax_a.text(pos[best], min(probs[i, best] + 0.04, 0.93), f"{probs[i, best]:.2f}", ha="center", va="bottom",
                  fontsize=_FONT - 1)
        _style(ax_a)
    axes[-1][0].set_xticks(groups, [f"axis {j + 1}" for j in range(dims)] if dims > 1 else ["cart-pole"])
    axes[-1][1].set_xticks(pos, [f"{j + 1}{s}" for j in range(dims) for s in ("−", "+")] if dims > 1 else ["push −", "push +"])
    axes[0][0].set_title("state x (learner input)", fontsize=_FONT + 1)
    axes[0][1].set_title("label: action probabilities softmax(y)", fontsize=_FONT + 1)
    fig.legend(*axes[0][0].get_legend_handles_labels(), ncols=4, fontsize=_FONT, loc="outside upper left",
               frameon=False, title="state variable of each axis:", title_fontsize=_FONT, alignment="left")
    if dims > 1:
        axes[-1][1].set_xlabel("axis, push direction", fontsize=_FONT)
    fig.suptitle(_title(ds, note), fontsize=_FONT + 2)
    return fig


def atari_action_names(task) -> list[str]:
    """The game's minimal action set as ale-py names it (``NOOP``, ``FIRE``, ``UPRIGHT``...); indices
    when ale-py is not installed."""
    from distillhub.families.atari import game_of

    game = game_of(task)
    names: list[str] = []
    try:
        from ale_py import ALEInterface, LoggerMode, roms

        ALEInterface.setLoggerMode(LoggerMode.Error)
        rom = roms.get_rom_path(re.sub(r"(?<!^)(?=[A-Z])", "_", game).lower())
        if rom is not None:  # None: a game whose ROM ale-py does not ship
            ale = ALEInterface()
            ale.loadROM(rom)
            names = [a.name for a in ale.getMinimalActionSet()]
    except Exception:  # noqa: BLE001 - ale-py missing or a ROM it does not ship: fall back to indices
        names = []
    return names if len(names) == task.n_actions else [f"action {i}" for i in range(task.n_actions)]


def _tile(features: np.ndarray) -> np.ndarray:
    """``[C, H, W]`` feature maps as one mosaic (NaN gaps), or a vector as a near-square grid."""
    if features.ndim == 1:
        n = features.size
        cols = 2 ** math.ceil(math.log2(math.sqrt(n)))
        rows = math.ceil(n / cols)
        out = np.full(rows * cols, np.nan)
        out[:n] = features
        return out.reshape(rows, cols)
    c, h, w = features.shape
    cols = 2 ** math.ceil(math.log2(math.sqrt(c)))
    rows = math.ceil(c / cols)
    out = np.full((rows * (h + 1) - 1, cols * (w + 1) - 1), np.nan)
    for i in range(c):
        r, q = divmod(i, cols)
        out[r * (h + 1): r * (h + 1) + h, q * (w + 1): q * (w + 1) + w] = features[i]
    return out


def _atari_figure(ds: Dataset, cap: int) -> Figure:
    import torch

    from distillhub.learners.cnn import encoder_forward

    n, note = _shown(ds, cap)
    level = int((ds.card.meta.get("encoder") or {}).get("level") or 0)
    x = ds.x[:n]
    probs = _softmax(ds.y[:n].numpy())
    names = atari_action_names(ds.task)
    feats = None
    if level:
        enc = {k: v for k, v in ds.extras.items() if k.startswith("encoder.")}
        with torch.no_grad():
            feats = encoder_forward(enc, x, level).numpy()
    cols = 4 + (feats is not None) + 1
    ratios = [1] * 4 + ([1.5] if feats is not None else []) + [2.2]
    row_h = max(1.35, 0.1 * len(names) + 0.35)
    fig = _figure(WIDTH_IN + (1.2 if feats is not None else 0), 0.8 + row_h * n)
    axes = fig.subplots(n, cols, squeeze=False, gridspec_kw={"width_ratios": ratios})
    frames = x.numpy()
    lo, hi = float(frames.min()), float(frames.max())
    if feats is not None:
        f_lo, f_hi = float(np.nanmin(feats)), float(np.nanmax(feats))
    for i in range(n):
        for t in range(4):
            ax = axes[i][t]
            ax.imshow(frames[i, t], cmap="gray", vmin=lo, vmax=hi, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"frame t{t - 3}" if t < 3 else "frame t", fontsize=_FONT)
        axes[i][0].set_ylabel(f"instance {i}", fontsize=_FONT)
        if feats is not None:
            ax = axes[i][4]
            im = ax.imshow(_tile(feats[i]), cmap="viridis", vmin=f_lo, vmax=f_hi, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"encoder(x), level {level}", fontsize=_FONT)
        ax = axes[i][-1]
        pos = np.arange(len(names))
        best = int(probs[i].argmax())
        ax.barh(pos, probs[i], color=[OKABE_ITO[3] if j == best else OKABE_ITO[0] for j in pos])
        ax.set_yticks(pos, names, fontsize=max(5, _FONT - 2 - len(names) // 10))
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        _style(ax, grid_axis="x")
        if i == 0:
            ax.set_title("softmax(y)", fontsize=_FONT)
    if feats is not None:
        fig.colorbar(im, ax=[axes[i][4] for i in range(n)], shrink=0.6, label="feature").ax.tick_params(labelsize=_FONT - 2)
    fig.suptitle(_title(ds, f", pixels in [{lo:.2f}, {hi:.2f}]{note}"), fontsize=_FONT + 2)
    return fig


# gymnasium's documented observation layout of the -v4 environments (Ant without contact forces);
# Humanoid and HumanoidStandup (376 entries) fall back to indices
_Q = ("x", "y", "z")
MUJOCO_OBS_V4: dict[str, tuple[str, ...]] = {
    "Reacher": ("cos θ1", "cos θ2", "sin θ1", "sin θ2", "target x", "target y", "ω1", "ω2",
                "tip−target x", "tip−target y", "tip−target z"),
    "InvertedDoublePendulum": ("cart x", "sin θ1", "sin θ2", "cos θ1", "cos θ2", "cart v", "ω1", "ω2",
                               "constraint 1", "constraint 2", "constraint 3"),
    "Hopper": ("z", "angle", "thigh", "leg", "foot", "vx", "vz", "ω angle", "ω thigh", "ω leg", "ω foot"),
    "HalfCheetah": ("z", "angle", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot", "vx", "vz", "ω angle",
                    "ω bthigh", "ω bshin", "ω bfoot", "ω fthigh", "ω fshin", "ω ffoot"),
    "Walker2d": ("z", "angle", "thigh", "leg", "foot", "thigh L", "leg L", "foot L", "vx", "vz", "ω angle",
                 "ω thigh", "ω leg", "ω foot", "ω thigh L", "ω leg L", "ω foot L"),
    "Ant": ("z", "qw", "qx", "qy", "qz", "hip 1", "ankle 1", "hip 2", "ankle 2", "hip 3", "ankle 3", "hip 4", "ankle 4",
            "vx", "vy", "vz", "ωx", "ωy", "ωz", "ω hip 1", "ω ankle 1", "ω hip 2", "ω ankle 2", "ω hip 3", "ω ankle 3",
            "ω hip 4", "ω ankle 4"),
}


def mujoco_observation_names(task) -> list[str]:
    """Names of the observation entries where gymnasium documents them (-v4; the -v5 layouts that keep
    -v4's order: HalfCheetah, Hopper, Walker2d, and Reacher/InvertedDoublePendulum minus their unused
    tail), else ``obs[i]``."""
    env, _, version = task.env_id.rpartition("-")
    names = MUJOCO_OBS_V4.get(env, ())
    if version != "v4" and env not in ("HalfCheetah", "Hopper", "Walker2d", "Reacher", "InvertedDoublePendulum"):
        names = ()
    names = names[: task.obs_dim]
    return list(names) if len(names) == task.obs_dim else [f"obs[{i}]" for i in range(task.obs_dim)]


def _mujoco_figure(ds: Dataset, cap: int) -> Figure:
    n, note = _shown(ds, cap)
    x = ds.x[:n].numpy()
    y = ds.y[:n].numpy()
    a = ds.task.n_actions
    y_ls = ds.extras.get("y_logstd")
    # one SGD step of log_std = 0 on MSE(log_std, y_logstd): log_std = 2 lr y_logstd / A (GaussianLearner.train)
    log_std = (2.0 * float(ds.inner_lr) * y_ls.numpy().reshape(-1) / a) if y_ls is not None else np.zeros(a)
    std = np.exp(log_std)
    obs_names = mujoco_observation_names(ds.task)
    d = len(obs_names)
    fig = _figure(WIDTH_IN, max(4.0, 1.6 + 0.055 * n))
    grid = fig.add_gridspec(2, 2, width_ratios=[max(3.0, min(d, 40) / 4), max(1.0, min(a, 17) / 4)],
                            height_ratios=[1, 4])
    ax_x = fig.add_subplot(grid[1, 0])
    ax_y = fig.add_subplot(grid[1, 1], sharey=ax_x)
    ax_s = fig.add_subplot(grid[0, 1])
    ax_t = fig.add_subplot(grid[0, 0])
    lim_x = float(np.abs(x).max()) or 1.0
    im = ax_x.imshow(x, cmap="RdBu_r", vmin=-lim_x, vmax=lim_x, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_x, label="normalised state", pad=0.01).ax.tick_params(labelsize=_FONT - 2)
    step = max(1, d // 40)
    ax_x.set_xticks(range(0, d, step), obs_names[::step], rotation=90, fontsize=_FONT - 2 if d <= 20 else _FONT - 3)
    ax_x.set_ylabel("instance", fontsize=_FONT)
    ax_x.tick_params(axis="y", labelsize=_FONT - 1)
    lim_y = float(np.abs(y).max()) or 1.0
    im = ax_y.imshow(y, cmap="PuOr_r", vmin=-lim_y, vmax=lim_y, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_y, label="action mean y", pad=0.02).ax.tick_params(labelsize=_FONT - 2)
    ax_y.set_xticks(range(a), [f"a{j}" for j in range(a)], fontsize=_FONT - 2, rotation=90 if a > 6 else 0)
    ax_y.tick_params(axis="y", labelleft=False)
    ax_s.bar(range(a), std, color=OKABE_ITO[2])
    ax_s.set_xlim(-0.5, a - 0.5)
    ax_s.set_xticks([])
    ax_s.set_ylim(0, float(std.max()) * 1.3)
    if a <= 8:
        for j, s in enumerate(std):
            ax_s.text(j, s, f"{s:.3g}", ha="center", va="bottom", fontsize=_FONT - 2)
    ax_s.set_title("shared std of every action", fontsize=_FONT)
    _style(ax_s)
    ax_t.axis("off")
    norm = ds.card.meta.get("observation_normalisation") or {}
    lines = [f"{ds.task.env_id}: {d} state dimensions, {a} actions",
             "std = exp(2 · inner lr · y_logstd / A)" + ("" if y_ls is not None else " (no y_logstd: 1)"),
             f"std from {std.min():.3g} to {std.max():.3g}",
             "states: " + ("normalised with the dataset's obs_mean/obs_var" if "obs_mean" in ds.extras or norm
                           else "in the learner's input space (no statistics shipped)")]
    ax_t.text(0, 0.5, "\n".join(lines), fontsize=_FONT, va="center", ha="left", transform=ax_t.transAxes)
    fig.suptitle(_title(ds, note), fontsize=_FONT + 2)
    return fig


def flat_figure(ds: Dataset, cap: int) -> Figure:
    """Flat observations of any task: continuous actions as MuJoCo's figure, discrete ones as the states
    beside the action probabilities softmax(y), one row per instance."""
    if ds.task.action_space == "continuous":
        return _mujoco_figure(ds, cap)
    n, note = _shown(ds, cap)
    x, probs = ds.x[:n].numpy(), _softmax(ds.y[:n].numpy())
    d, a = x.shape[1], probs.shape[1]
    fig = _figure(WIDTH_IN, max(3.0, 1.4 + 0.3 * n))
    ax_x, ax_y = fig.subplots(1, 2, sharey=True, gridspec_kw={"width_ratios": [max(2.0, d / 3), max(1.0, a / 3)]})
    lim = float(np.abs(x).max()) or 1.0
    im = ax_x.imshow(x, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_x, label="state", pad=0.01).ax.tick_params(labelsize=_FONT - 2)
    ax_x.set_xticks(range(d), [f"obs[{i}]" for i in range(d)], rotation=90, fontsize=_FONT - 2)
    ax_x.set_ylabel("instance", fontsize=_FONT)
    ax_x.set_yticks(range(n))
    im = ax_y.imshow(probs, cmap="Greens", vmin=0, vmax=1, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_y, label="action probability softmax(y)", pad=0.02).ax.tick_params(labelsize=_FONT - 2)
    ax_y.set_xticks(range(a), [f"a{j}" for j in range(a)], fontsize=_FONT - 2)
    for i in range(n):
        for j in range(a):
            ax_y.text(j, i, f"{probs[i, j]:.2f}", ha="center", va="center", fontsize=_FONT - 2)
    fig.suptitle(_title(ds, note), fontsize=_FONT + 2)
    return fig


# ============================================================================================ previews
def card_text_with_preview(text: str, link: str = PREVIEW_FILE) -> str:
    """A card's text with ``![...](link)`` under the body's first heading (unchanged if it has one)."""
    if f"]({link})" in text:
        return text
    end = text.find("\n---", 3) if text.startswith("---") else -1
    head, body = (text[: end + 4], text[end + 4:]) if end >= 0 else ("", text)
    image = f"![{PREVIEW_ALT}]({link})\n"
    m = re.search(r"^# .*\n", body, flags=re.MULTILINE)
    if m:
        body = body[: m.end()] + "\n" + image + body[m.end():]
    else:
        body = "\n" + image + "\n" + body.lstrip("\n")
    return head + body


def write_preview(ds: Dataset, folder: str | os.PathLike) -> Path:
    """Render ``ds`` to ``folder/preview.png`` (the picture a card embeds) and return the path."""
    return save_figure(dataset_figure(ds), Path(folder) / PREVIEW_FILE)


def add_preview(ds: Dataset, folder: str | os.PathLike, staging: str | os.PathLike) -> Path:
    """For ``push``: put ``preview.png`` into ``staging`` (``folder``'s own when it has one, else drawn
    from ``ds``) and make ``staging/README.md`` embed it, so the Hub page shows the data."""
    import shutil

    from distillhub.dataset import CARD_FILE, file_problem

    src, staging = Path(folder) / PREVIEW_FILE, Path(staging)
    if file_problem(src) is None:
        shutil.copyfile(src, staging / PREVIEW_FILE)
    else:
        write_preview(ds, staging)
    card = staging / CARD_FILE
    text = card.read_text(encoding="utf-8")
    linked = card_text_with_preview(text)
    if linked != text:
        card.write_text(linked, encoding="utf-8")
    return staging / PREVIEW_FILE


# ============================================================================================ tables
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
    fig = _figure(WIDTH_IN, min(9.0, 1.3 + 0.5 * len(rows)))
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
            ax.text(j, i, text, ha="center", va="center", fontsize=_FONT - 1, color="black" if light else "white")
    ax.set_xticks(range(len(cols)), [columns_fmt(c) for c in cols], fontsize=_FONT)
    ax.set_yticks(range(len(rows)), [index_fmt(r) for r in rows], fontsize=_FONT)
    ax.xaxis.tick_top()
    fig.colorbar(im, ax=ax, label="mean score across learners", pad=0.01).ax.tick_params(labelsize=_FONT - 1)
    fig.suptitle(_wrap(title, 95), fontsize=_FONT + 1)
    return fig


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def _grouped_bars(long: pd.DataFrame, *, index: str, columns: str, title: str,
                  order: Sequence[str] | None = None) -> Figure:
    """One small panel per row (its own scale: MuJoCo returns span five orders of magnitude), one bar
    per column with its std; the colour of a column is the same in every panel, and quoted paper
    numbers (a column named ``paper...``) are hatched."""
    rows = list(dict.fromkeys(long[index]))
    present = list(dict.fromkeys(long[columns]))
    cols = [c for c in (order or ()) if c in present] + [c for c in present if c not in (order or ())]
    colour = {c: OKABE_ITO[i % len(OKABE_ITO)] for i, c in enumerate(cols)}
    hatch = {c: "//" if str(c).lower().startswith("paper") else None for c in cols}
    ncols = 4 if len(rows) > 6 else min(3, len(rows))
    nrows = math.ceil(len(rows) / ncols)
    fig = _figure(WIDTH_IN, 1.2 + 2.0 * nrows + 0.18 * math.ceil(len(cols) / 3))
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
        ax.set_title(_wrap(str(label), 34), fontsize=_FONT)
        _style(ax)
    for k in range(len(rows), nrows * ncols):
        axes[k // ncols][k % ncols].axis("off")
    from matplotlib.patches import Patch

    fig.legend(handles=[Patch(facecolor=colour[c], hatch=hatch[c], edgecolor="white" if hatch[c] else colour[c],
                              label=str(c)) for c in cols], loc="outside lower center",
               ncols=min(4 if sum(len(str(c)) for c in cols) < 110 else 2, len(cols)), fontsize=_FONT - 1,
               frameon=False)
    fig.suptitle(_wrap(title + " (bars: mean, whiskers: ± std across learners)", 95), fontsize=_FONT + 1)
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

    fig = _figure(WIDTH_IN, 5.2)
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
    ax.set_xlabel({"one_step": "one-step score (mean over learners)"}.get(x, x), fontsize=_FONT)
    ax.set_ylabel("RL return after PPO (mean over seeds; whiskers: std)" if y == "gt_mean" else y, fontsize=_FONT)
    _style(ax, grid_axis="both")
    ax.legend(title="hidden layers" if by_depth else "activation", fontsize=_FONT - 1, title_fontsize=_FONT - 1,
              frameon=False, loc="best")
    head = f"Spearman rho = {rho:.2f} over {len(archs)} architectures"
    fig.suptitle((_wrap(title, 110) + "\n" if title else "") + head, fontsize=_FONT + 1)
    return fig


# ============================================================================================ curves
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
    fig = _figure(WIDTH_IN, 5.6 + 0.2 * math.ceil(len(data) / 3))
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
            _style(ax, grid_axis="both")
            if not any(len(ln.get_xdata()) for ln in ax.lines):
                ax.text(0.5, 0.5, f"no {key} in these runs", ha="center", va="center", transform=ax.transAxes,
                        fontsize=_FONT, color="0.4")
                ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(key, fontsize=_FONT)
            if row == 1:
                ax.set_xlabel(xlabel, fontsize=_FONT)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=OKABE_ITO[k % len(OKABE_ITO)], ls=styles[(k // len(OKABE_ITO)) % len(styles)],
                      lw=1.2, label=name) for k, name in enumerate(labels)]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(3, len(data)), fontsize=_FONT - 1,
               frameon=False)
    fig.suptitle(_wrap(title or f"{len(data)} run(s): " + ", ".join(labels), 110), fontsize=_FONT + 1)
    return fig

