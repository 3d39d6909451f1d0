"""Regenerate every committed picture: the bundled datasets' previews and the tables' plots.

    python scripts/make_previews.py [--no-tables]

- ``distillhub/data/<name>/preview.png`` for each bundled dataset (``distillhub.plots.dataset_figure``;
  over 100 KB, fewer instances in a 256-colour palette),
  and the link to it in the dataset's card (``README.md``) and in its index card
  (``cards/distillhub/<name>.md``, linking the bundled file); existing links are left as they are;
- ``eval/results/<name>.png`` for each definition in ``eval/`` whose saved results (``<name>.csv``)
  have a picture (``distillhub table DEF --plot-only``); nothing is evaluated.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from PIL import Image

from distillhub.dataset import CARD_FILE, Dataset
from distillhub.experiments import load_experiment
from distillhub.plots import (
    PREVIEW_FILE,
    card_text_with_preview,
    dataset_figure,
    save_figure,
    table_plot_from_results,
    write_preview,
)
from distillhub.registry import bundled_names, bundled_path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 100_000  # bytes: previews are committed and shipped in the wheel


def _link(path: Path, link: str) -> None:
    text = path.read_text(encoding="utf-8")
    new = card_text_with_preview(text, link)
    if new != text:
        path.write_text(new, encoding="utf-8")
        print(f"  linked from {path.relative_to(ROOT)}")


def _fitted_preview(ds: Dataset, folder: Path) -> Path:
    """The dataset's preview under LIMIT bytes: the full picture if it fits, else fewer instances, each in a
    256-colour palette (an Atari set's distilled frames are pixel noise that PNG cannot compress)."""
    png = write_preview(ds, folder)
    for n in (3, 2, 1):
        if png.stat().st_size <= LIMIT:
            break
        png = save_figure(dataset_figure(ds, max_instances=n), folder / PREVIEW_FILE)
        with Image.open(png) as im:
            palette = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        palette.save(png, format="PNG", optimize=True)
    return png


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-tables", action="store_true", help="only the dataset previews")
    args = ap.parse_args()

    for short in bundled_names():
        folder = bundled_path(short)
        png = _fitted_preview(Dataset.load(folder), folder)
        size = png.stat().st_size
        print(f"{png.relative_to(ROOT)}: {size / 1000:.0f} KB" + ("  (over 100 KB!)" if size > LIMIT else ""))
        _link(folder / CARD_FILE, PREVIEW_FILE)
        index_card = ROOT / "cards" / "distillhub" / f"{short}.md"
        if index_card.is_file():
            _link(index_card, os.path.relpath(png, index_card.parent))

    if not args.no_tables:
        results = ROOT / "eval" / "results"
        for definition in sorted((ROOT / "eval").glob("*.yaml")):
            exp = load_experiment(definition)
            if not (results / f"{exp.name}.csv").is_file():
                continue
            png = table_plot_from_results(exp, results)
            if png is not None:
                print(f"{png.relative_to(ROOT)}: {png.stat().st_size / 1000:.0f} KB")


if __name__ == "__main__":
    main()
