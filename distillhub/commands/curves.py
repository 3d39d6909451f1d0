"""``distillhub curves``: the learning curves of several runs in one picture."""

from __future__ import annotations

import argparse

from distillhub.commands.base import Command, Parser


def _curves_args(cu: Parser) -> None:
    cu.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders (distillhub distill/rl --out)")
    cu.add_argument("-o", "--output", metavar="FILE.png", default="curves.png", help="the PNG to write (default: curves.png)")
    cu.add_argument("--title", help="figure title (default: the runs' names)")


def run_curves(args: argparse.Namespace) -> int:
    from distillhub.plots import curves_figure, figure_pixels, save_figure

    fig = curves_figure(args.runs, title=args.title)
    w, h = figure_pixels(fig)
    print(f"wrote {save_figure(fig, args.output)} ({w} x {h} px, {len(args.runs)} run(s))")
    return 0


CURVES = Command(
    "curves", help="overlay the learning curves of runs",
    description="Overlay the training return and evaluation score of several runs (their "
    "curves.csv) against (meta-)epoch and wall time, to compare seeds or ladder levels.",
    build=_curves_args, run=run_curves,
)
