"""Re-measure the results of the bundled datasets' cards that an evaluation protocol change affects.

    python scripts/reevaluate_cards.py              # every bundled card, protocol v2
    python scripts/reevaluate_cards.py --dry-run    # print old and new numbers, write nothing
    python scripts/make_cards.py                    # then: the index cards follow the bundled ones

Protocol v2 (docs/protocol.md#evaluation) cuts a discrete-action cell into chunks of 25 learners, so a card row
of more than 25 learners with discrete actions changes once; rows of continuous control or of at most 25
learners are the same under both and are left alone. Each affected row is evaluated again with its own
distribution, counts and seed and marked ``protocol: v2``; only the card (``README.md``) is rewritten, never the
tensors, so the dataset's sha256 and the index's pins stay as they are.
"""

from __future__ import annotations

import argparse

from distillhub.artifact import CARD_FILE
from distillhub.card import render_card, results_markdown
from distillhub.dataset import Dataset
from distillhub.evaluate.core import evaluate
from distillhub.evaluate.guards import CHUNK_LEARNERS
from distillhub.registry import bundled_names, bundled_path

KEEP = ("distribution", "n_learners", "n_episodes", "seed", "mean", "std", "iqm", "ci_low", "ci_high", "seconds")
NOTE = ("Evaluation protocol v2 (distillhub's `docs/protocol.md`, Evaluation): a cell's learners in chunks of 25 with "
        "seeds of their own.\n\n")


def affected(ds: Dataset, row: dict) -> bool:
    return (ds.task.action_space == "discrete" and int(row.get("n_learners", 0)) > CHUNK_LEARNERS
            and row.get("protocol") != "v2")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dry-run", action="store_true", help="print the old and new numbers; write nothing")
    ap.add_argument("names", nargs="*", help="bundled names (default: all)")
    args = ap.parse_args()
    for name in args.names or bundled_names():
        folder = bundled_path(name)
        assert folder is not None, name
        ds = Dataset.load(folder)
        old = [dict(r) for r in ds.card.meta.get("results") or []]
        new = []
        for row in old:
            if not affected(ds, row):
                new.append(row)
                continue
            r = evaluate(ds, row["distribution"], n_learners=int(row["n_learners"]), n_episodes=int(row["n_episodes"]),
                         seed=int(row.get("seed", 0))).row()
            fresh = {k: round(float(r[k]), 4) if isinstance(r[k], float) else r[k] for k in KEEP if k in r}
            fresh["protocol"] = "v2"
            new.append(fresh)
            print(f"{name} {row['distribution']} {row['n_learners']} x {row['n_episodes']}: "
                  f"{row['mean']:.1f} ± {row['std']:.1f} -> {fresh['mean']:.1f} ± {fresh['std']:.1f}")
        if new == old or args.dry_run:
            continue
        body = ds.card.body
        table = results_markdown(old)
        assert table in body, f"{name}: the card's body has no results table to replace"
        body = body.replace(table, NOTE + results_markdown(new) if NOTE not in body else results_markdown(new))
        ds.card.meta["results"] = new
        ds.card.body = body
        (folder / CARD_FILE).write_text(render_card(ds.card), encoding="utf-8")
        Dataset.load(folder)  # the card still validates
        print(f"wrote {folder / CARD_FILE}")


if __name__ == "__main__":
    main()
