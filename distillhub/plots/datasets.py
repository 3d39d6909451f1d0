"""A dataset's picture: each instance beside its label, drawn the way its task family reads (the families call
these from their ``figure`` method)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from distillhub.plots.base import FONT, OKABE_ITO, WIDTH_IN, new_figure, softmax, style_axes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Dataset = Any  # a distillhub.dataset.Dataset; that module sits above this layer, so the annotation stays loose

__all__ = ["CARTPOLE_VARS", "MUJOCO_OBS_V4", "atari_figure", "cartpole_figure", "dataset_figure", "flat_figure",
           "mujoco_figure", "mujoco_observation_names"]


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


def _shown(ds: Dataset, cap: int) -> tuple[int, str]:
    n = min(ds.k, cap)
    return n, (f" (first {n} of {ds.k} shown)" if n < ds.k else "")


def _title(ds: Dataset, extra: str = "") -> str:
    return f"{ds.name}: k = {ds.k}, inner lr {float(ds.inner_lr):.4g}{extra}"


CARTPOLE_VARS = ("$x$", r"$\dot{x}$", r"$\theta$", r"$\dot{\theta}$")
MAX_AXES = 16
"""Most cart-pole axes a picture draws (the first ones; the title says so). Each axis is four bars, two action
bars and their tick labels in every instance's row: 16 are still readable, and a 25,000-axis set (an ``x`` of
100,000 values) drawn whole would be 150,000 bars per row and take matplotlib many minutes."""
MAX_TICKS = 40
"""Most tick labels along a heatmap's feature axis (every ``d // 40``-th feature is named)."""


def cartpole_figure(ds: Dataset, cap: int) -> Figure:
    """Cart-pole: each instance's state as bars grouped per axis, its label as action probabilities, for the first
    :data:`MAX_AXES` axes (the probabilities are softmax(y) over every action, so those shown may sum to less
    than 1)."""
    total = int(ds.task.env_kwargs["dims"])
    dims = min(total, MAX_AXES)
    n, note = _shown(ds, cap)
    if dims < total:
        note += f" (axes 1-{dims} of {total} shown)"
    x = ds.x[:n].numpy().reshape(n, total, 4)[:, :dims]
    every = softmax(ds.y[:n].numpy())  # over all 2 * total actions
    probs = every[:, : 2 * dims]
    fig = new_figure(WIDTH_IN, 0.9 + 1.25 * n)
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
        ax_s.set_ylabel(f"instance {i}", fontsize=FONT)
        style_axes(ax_s)
        # actions 2j and 2j+1 push axis j with -F and +F
        pos = np.array([j + s * 0.2 for j in range(dims) for s in (-1, 1)])
        ax_a.bar(pos, probs[i], 0.38, color=[OKABE_ITO[4], OKABE_ITO[5]] * dims)
        ax_a.set_ylim(0, 1)
        best = int(probs[i].argmax())
        ax_a.text(pos[best], min(probs[i, best] + 0.04, 0.93), f"{probs[i, best]:.2f}", ha="center", va="bottom",
                  fontsize=FONT - 1)
        if dims < total:  # the most probable action may be on an axis left out: name it
            top = int(every[i].argmax())
            ax_a.text(0.98, 0.95, f"most probable of all {2 * total}: axis {top // 2 + 1} {'−+'[top % 2]} "
                      f"({every[i, top]:.2g})", transform=ax_a.transAxes, ha="right", va="top", fontsize=FONT - 2)
        style_axes(ax_a)
    if dims > 6:  # numbers, one per axis: "axis 12" and "12−", "12+" would overlap
        axes[-1][0].set_xticks(groups, [str(j + 1) for j in range(dims)], fontsize=FONT - 1)
        axes[-1][1].set_xticks(groups, [str(j + 1) for j in range(dims)], fontsize=FONT - 1)
        axes[-1][0].set_xlabel("axis", fontsize=FONT)
    else:
        axes[-1][0].set_xticks(groups, [f"axis {j + 1}" for j in range(dims)] if dims > 1 else ["cart-pole"])
        axes[-1][1].set_xticks(pos, [f"{j + 1}{s}" for j in range(dims) for s in ("−", "+")] if dims > 1
                               else ["push −", "push +"])
    axes[0][0].set_title("state x (learner input)", fontsize=FONT + 1)
    axes[0][1].set_title("label: action probabilities softmax(y)", fontsize=FONT + 1)
    fig.legend(*axes[0][0].get_legend_handles_labels(), ncols=4, fontsize=FONT, loc="outside upper left",
               frameon=False, title="state variable of each axis:", title_fontsize=FONT, alignment="left")
    if dims > 1:
        axes[-1][1].set_xlabel("axis, push direction" + (" (− left bar, + right bar)" if dims > 6 else ""),
                               fontsize=FONT)
    fig.suptitle(_title(ds, note), fontsize=FONT + 2)
    return fig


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


def atari_figure(ds: Dataset, cap: int, action_names: Sequence[str]) -> Figure:
    """Atari: the stacked frames, the encoder's features where the dataset ships an encoder, and the action
    probabilities over ``action_names`` (the family names the game's minimal action set)."""
    import torch

    from distillhub.learners.cnn import encoder_forward

    n, note = _shown(ds, cap)
    level = int((ds.card.meta.get("encoder") or {}).get("level") or 0)
    x = ds.x[:n]
    probs = softmax(ds.y[:n].numpy())
    names = list(action_names)
    feats = None
    if level:
        enc = {k: v for k, v in ds.extras.items() if k.startswith("encoder.")}
        with torch.no_grad():
            feats = encoder_forward(enc, x, level).numpy()
    cols = 4 + (feats is not None) + 1
    ratios = [1] * 4 + ([1.5] if feats is not None else []) + [2.2]
    row_h = max(1.35, 0.1 * len(names) + 0.35)
    fig = new_figure(WIDTH_IN + (1.2 if feats is not None else 0), 0.8 + row_h * n)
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
                ax.set_title(f"frame t{t - 3}" if t < 3 else "frame t", fontsize=FONT)
        axes[i][0].set_ylabel(f"instance {i}", fontsize=FONT)
        if feats is not None:
            ax = axes[i][4]
            im = ax.imshow(_tile(feats[i]), cmap="viridis", vmin=f_lo, vmax=f_hi, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"encoder(x), level {level}", fontsize=FONT)
        ax = axes[i][-1]
        pos = np.arange(len(names))
        best = int(probs[i].argmax())
        ax.barh(pos, probs[i], color=[OKABE_ITO[3] if j == best else OKABE_ITO[0] for j in pos])
        ax.set_yticks(pos, names, fontsize=max(5, FONT - 2 - len(names) // 10))
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        style_axes(ax, grid_axis="x")
        if i == 0:
            ax.set_title("softmax(y)", fontsize=FONT)
    if feats is not None:
        fig.colorbar(im, ax=[axes[i][4] for i in range(n)], shrink=0.6, label="feature").ax.tick_params(labelsize=FONT - 2)
    fig.suptitle(_title(ds, f", pixels in [{lo:.2f}, {hi:.2f}]{note}"), fontsize=FONT + 2)
    return fig


# gymnasium's documented observation layout of the -v4 environments (Ant without contact forces);
# Humanoid and HumanoidStandup (376 entries) fall back to indices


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


def mujoco_figure(ds: Dataset, cap: int) -> Figure:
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
    fig = new_figure(WIDTH_IN, max(4.0, 1.6 + 0.055 * n))
    grid = fig.add_gridspec(2, 2, width_ratios=[max(3.0, min(d, 40) / 4), max(1.0, min(a, 17) / 4)],
                            height_ratios=[1, 4])
    ax_x = fig.add_subplot(grid[1, 0])
    ax_y = fig.add_subplot(grid[1, 1], sharey=ax_x)
    ax_s = fig.add_subplot(grid[0, 1])
    ax_t = fig.add_subplot(grid[0, 0])
    lim_x = float(np.abs(x).max()) or 1.0
    im = ax_x.imshow(x, cmap="RdBu_r", vmin=-lim_x, vmax=lim_x, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_x, label="normalised state", pad=0.01).ax.tick_params(labelsize=FONT - 2)
    step = max(1, d // MAX_TICKS)
    ax_x.set_xticks(range(0, d, step), obs_names[::step], rotation=90, fontsize=FONT - 2 if d <= 20 else FONT - 3)
    ax_x.set_ylabel("instance", fontsize=FONT)
    ax_x.tick_params(axis="y", labelsize=FONT - 1)
    lim_y = float(np.abs(y).max()) or 1.0
    im = ax_y.imshow(y, cmap="PuOr_r", vmin=-lim_y, vmax=lim_y, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_y, label="action mean y", pad=0.02).ax.tick_params(labelsize=FONT - 2)
    ax_y.set_xticks(range(a), [f"a{j}" for j in range(a)], fontsize=FONT - 2, rotation=90 if a > 6 else 0)
    ax_y.tick_params(axis="y", labelleft=False)
    ax_s.bar(range(a), std, color=OKABE_ITO[2])
    ax_s.set_xlim(-0.5, a - 0.5)
    ax_s.set_xticks([])
    ax_s.set_ylim(0, float(std.max()) * 1.3)
    if a <= 8:
        for j, s in enumerate(std):
            ax_s.text(j, s, f"{s:.3g}", ha="center", va="bottom", fontsize=FONT - 2)
    ax_s.set_title("shared std of every action", fontsize=FONT)
    style_axes(ax_s)
    ax_t.axis("off")
    norm = ds.card.meta.get("observation_normalisation") or {}
    lines = [f"{ds.task.env_id}: {d} state dimensions, {a} actions",
             "std = exp(2 · inner lr · y_logstd / A)" + ("" if y_ls is not None else " (no y_logstd: 1)"),
             f"std from {std.min():.3g} to {std.max():.3g}",
             "states: " + ("normalised with the dataset's obs_mean/obs_var" if "obs_mean" in ds.extras or norm
                           else "in the learner's input space (no statistics shipped)")]
    ax_t.text(0, 0.5, "\n".join(lines), fontsize=FONT, va="center", ha="left", transform=ax_t.transAxes)
    fig.suptitle(_title(ds, note), fontsize=FONT + 2)
    return fig


def flat_figure(ds: Dataset, cap: int) -> Figure:
    """Flat observations of any task: continuous actions as MuJoCo's figure, discrete ones as the states
    beside the action probabilities softmax(y), one row per instance."""
    if ds.task.action_space == "continuous":
        return mujoco_figure(ds, cap)
    n, note = _shown(ds, cap)
    x, probs = ds.x[:n].numpy(), softmax(ds.y[:n].numpy())
    d, a = x.shape[1], probs.shape[1]
    fig = new_figure(WIDTH_IN, max(3.0, 1.4 + 0.3 * n))
    ax_x, ax_y = fig.subplots(1, 2, sharey=True, gridspec_kw={"width_ratios": [max(2.0, d / 3), max(1.0, a / 3)]})
    lim = float(np.abs(x).max()) or 1.0
    im = ax_x.imshow(x, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_x, label="state", pad=0.01).ax.tick_params(labelsize=FONT - 2)
    step = max(1, d // MAX_TICKS)
    ax_x.set_xticks(range(0, d, step), [f"obs[{i}]" for i in range(0, d, step)], rotation=90, fontsize=FONT - 2)
    ax_x.set_ylabel("instance", fontsize=FONT)
    ax_x.set_yticks(range(n))
    im = ax_y.imshow(probs, cmap="Greens", vmin=0, vmax=1, aspect="auto", interpolation="nearest")
    fig.colorbar(im, ax=ax_y, label="action probability softmax(y)", pad=0.02).ax.tick_params(labelsize=FONT - 2)
    ax_y.set_xticks(range(a), [f"a{j}" for j in range(a)], fontsize=FONT - 2)
    for i in range(n):
        for j in range(a):
            ax_y.text(j, i, f"{probs[i, j]:.2f}", ha="center", va="center", fontsize=FONT - 2)
    fig.suptitle(_title(ds, note), fontsize=FONT + 2)
    return fig
