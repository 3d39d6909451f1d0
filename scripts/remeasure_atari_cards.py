"""Re-measure the bundled Atari datasets' cards on a seed that took no part in choosing them (issue 35).

    python scripts/remeasure_atari_cards.py                    # measure at seed 100, check seeds 101, 102, 8
    python scripts/remeasure_atari_cards.py --dry-run          # print only

A run keeps its best periodic evaluation (32 learners x 1 episode, selection seed 1234), so a score from the
selection seed, or from one short evaluation, overstates what a user gets. The card's result becomes 32 learners
x 2 episodes (64 episodes) at ``--seed`` under evaluation protocol v2, with the selection seed and the evaluation
seed recorded; the other ``--check`` seeds are then evaluated the same way and the script says whether each mean
lands inside the card's 95% interval. Only ``README.md`` is rewritten (never the tensors: the sha256 stays).
"""

from __future__ import annotations

import argparse
import json

from distillhub.artifact import CARD_FILE
from distillhub.card import render_card, results_markdown
from distillhub.dataset import Dataset
from distillhub.distill.ppmo import SELECTION_SEED
from distillhub.evaluate.core import evaluate
from distillhub.registry import bundled_names, bundled_path

KEEP = ("distribution", "n_learners", "n_episodes", "seed", "mean", "std", "iqm", "ci_low", "ci_high", "seconds")



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=100, help="the evaluation seed the card records (default: 100)")
    ap.add_argument("--check", default="101,102,8", help="other seeds to evaluate against the card's interval")
    ap.add_argument("--agents", type=int, default=32)
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--dry-run", action="store_true")
    ap.add_argument("names", nargs="*")
    args = ap.parse_args()
    names = args.names or [n for n in bundled_names() if Dataset.load(bundled_path(n)).task.family == "atari"]
    record = {}
    for name in names:
        folder = bundled_path(name)
        assert folder is not None, name
        ds = Dataset.load(folder)
        r = evaluate(ds, "lambda", n_learners=args.agents, n_episodes=args.episodes, seed=args.seed).row()
        row = {k: round(float(r[k]), 4) if isinstance(r[k], float) else r[k] for k in KEEP if k in r}
        row.update({"protocol": "v2", "selection_seed": SELECTION_SEED})
        print(f"{name}: seed {args.seed}, {args.agents} x {args.episodes}: {row['mean']:.1f} ± {row['std']:.1f}, "
              f"95% CI [{row['ci_low']:.1f}, {row['ci_high']:.1f}] ({row['seconds']:.0f} s)", flush=True)
        checks = []
        for s in (int(x) for x in args.check.split(",") if x):
            c = evaluate(ds, "lambda", n_learners=args.agents, n_episodes=args.episodes, seed=s)
            mean = float(c.scores.mean())
            inside = row["ci_low"] <= mean <= row["ci_high"]
            checks.append({"seed": s, "mean": round(mean, 1), "inside": inside})
            print(f"  seed {s}: {mean:.1f} {'inside' if inside else 'OUTSIDE'} the interval", flush=True)
        record[name] = {"card": row, "checks": checks, "old": ds.card.meta.get("results")}
        if args.dry_run:
            continue
        old = ds.card.meta.get("results") or []
        table = results_markdown(old)
        assert table in ds.card.body, f"{name}: no results table in the card's body"
        note = (f"Measured on evaluation seed {args.seed}, which took no part in choosing the dataset (the run kept its "
                f"best periodic 32 x 1 evaluation at selection seed {SELECTION_SEED}); evaluation protocol v2.\n\n")
        ds.card.meta["results"] = [row]
        ds.card.body = ds.card.body.replace(table, note + results_markdown([row]))
        (folder / CARD_FILE).write_text(render_card(ds.card), encoding="utf-8")
        Dataset.load(folder)
        print(f"wrote {folder / CARD_FILE}")
    print(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
