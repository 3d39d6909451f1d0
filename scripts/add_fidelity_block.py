"""Write a fidelity study's result into its bundled dataset's card as the ``fidelity`` block, and refresh the index.

    python scripts/add_fidelity_block.py eval/fidelity_gt.yaml [--results-dir eval/results]

Reads the study's saved results (``distillhub table STUDY`` writes them; nothing is evaluated or trained), builds the
block with :func:`distillhub.fidelity.fidelity_card_block` and writes it into ``distillhub/data/NAME/README.md``
(only the card: the dataset's tensors and sha256 stay). Then run ``python scripts/make_cards.py`` so that ``distillhub
list --sort fidelity``, ``show`` and the site read it from the index.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from distillhub.card import parse_card, render_card
from distillhub.experiments.definition import load_experiment
from distillhub.experiments.nasbench import read_fidelity_result
from distillhub.fidelity import fidelity_card_block
from distillhub.registry import bundled_names, bundled_path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", type=Path, help="the study's definition, e.g. eval/fidelity_gt.yaml")
    ap.add_argument("--results-dir", type=Path, help="where its results were saved (default: results/ beside it)")
    args = ap.parse_args()
    exp = load_experiment(args.study)
    result = read_fidelity_result(exp, args.results_dir)
    short = result.dataset.split("/")[-1]
    if short not in bundled_names():
        raise SystemExit(f"{result.dataset} is not a bundled dataset: its card is not in this project")
    path = bundled_path(short) / "README.md"
    card = parse_card(path.read_text(encoding="utf-8"), source=str(path))
    block = fidelity_card_block(result, study=f"{exp.path.as_posix()}: {exp.title}")
    card.meta["fidelity"] = block
    path.write_text(render_card(card), encoding="utf-8")
    print(f"{path}: fidelity block of {exp.path} written (one-step rho {block['spearman']['value']}); now run "
          "python scripts/make_cards.py")


if __name__ == "__main__":
    main()
