"""Export the last dataset of a PPMO run folder (its checkpoint's current tensors), not the one the run's periodic
evaluation selected.

    python scripts/export_last_dataset.py RUN_FOLDER OUT_FOLDER

A run saves the dataset of its best periodic evaluation; where that evaluation measures something other than what a
study asks (the mean one-step score over a space, where a NAS study asks how well it ranks), the last dataset is the
other candidate. Its card records the meta-epoch and that no selection took place; nothing is trained or evaluated.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from distillhub.distill.ppmo import PPMORun
from distillhub.distill.runlog import load_checkpoint
from distillhub.distill.settings import PPMOSettings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a PPMO run folder (run.json and checkpoint.pt)")
    ap.add_argument("out", type=Path, help="folder to write the dataset into")
    args = ap.parse_args()
    if not (args.run / "run.json").is_file() or not (args.run / "checkpoint.pt").is_file():
        ap.error(f"{args.run} is not a PPMO run folder (it needs run.json and checkpoint.pt)")
    settings = json.loads((args.run / "run.json").read_text())["settings"]
    known = {f.name for f in dataclasses.fields(PPMOSettings)}
    run = PPMORun(PPMOSettings(**{k: v for k, v in settings.items() if k in known}), args.run)
    try:
        run.load_state_dict(load_checkpoint(run.checkpoint_path))
        ds = run.current_dataset()
    finally:
        run.env.close()
    ds.card.meta["provenance"] = {
        "kind": "distilled", "algorithm": "ppmo", "meta_epochs": run.epoch, "selected_meta_epoch": run.epoch,
        "selection": "the last meta-epoch (no selection)", "initialised_from": settings.get("init_from"),
        "wall_time_s": round(run.elapsed, 1), "seed": run.s.seed}
    ds.card.meta["description"] = (f"The last dataset ({run.epoch} meta-epochs) of distillhub's PPMO on {run.task.env_id} "
                                   f"for the `{run.s.distribution}` learner distribution.")
    ds.save(args.out)
    print(f"meta-epoch {run.epoch}: {args.out}")


if __name__ == "__main__":
    main()
