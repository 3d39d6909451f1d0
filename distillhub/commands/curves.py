"""``distillhub curves``: the learning curves of several runs in one picture."""

from __future__ import annotations

import argparse

from distillhub.commands.base import Command, Parser


def _curves_args(cu: Parser) -> None:
    cu.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders (distillhub distill/rl --out)")
    cu.add_argument("-o", "--output", "--out", metavar="FILE.png", default="curves.png",
                    help="the PNG to write (default: curves.png; --out is another spelling)")
    cu.add_argument("--title", help="figure title (default: the runs' names)")


def run_curves(args: argparse.Namespace) -> int:
    from pathlib import Path

    from distillhub.commands.base import check_output_file
    from distillhub.errors import RunNotFoundError, one_line, path_kind, strip_control
    from distillhub.plots import check_png_path, curves_figure, figure_pixels, save_figure

    for run in args.runs:  # a FIFO or a device named for what it is, not "has no curves.csv"
        kind = path_kind(Path(run).expanduser())
        if kind not in ("a folder", "a file", "nothing"):  # (a file: its curves.csv itself)
            raise RunNotFoundError(f"RUN_DIR {run} is {kind}, not a run folder: name the folder a distill or rl run "
                                   "wrote (its --output)", path=str(run))
    # before any run is read: a device, a folder, an input's own file or a folder that is not there
    check_output_file(args.output, inputs=[str(Path(run) / "curves.csv") for run in args.runs] + list(args.runs))
    check_png_path(args.output)
    title = strip_control(args.title) if args.title is not None else None  # drawn in the picture as given
    fig = curves_figure(args.runs, title=title)
    w, h = figure_pixels(fig)
    print(one_line(f"wrote {save_figure(fig, args.output)} ({w} x {h} px, {len(args.runs)} run(s))"))
    return 0


CURVES = Command(
    "curves", help="overlay the learning curves of runs",
    description="Overlay the training return and evaluation score of several runs (their "
    "curves.csv) against (meta-)epoch and wall time, to compare seeds or ladder levels.",
    build=_curves_args, run=run_curves,
)
