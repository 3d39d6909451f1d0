"""How many different instances a dataset really holds, as its learners see them.

    python scripts/instance_diversity.py distillhub/centipede-k10-l4 rl2sl/centipede-k10-l3 ...

One row per dataset (a registered name or a folder): k, the encoder level, the mean cosine between the
instances' encodings (the encoder's output on ``x``; ``x`` itself without an encoder), the share of their
energy in the top singular direction, and the labels' standard deviation across instances (mean over
actions). A one-step learner's update is a sum over instances of ``label x encoding``: when the encodings are
collinear (cosine near 1, top share near 1) the update has rank 1 and every state gets the same action
order, a held button, whatever the labels say. The authors' Atari datasets sit near cosine 0.1-0.3.
"""

from __future__ import annotations

import argparse
import sys

import torch


def instance_diversity(ds) -> dict[str, float]:
    """The row this script prints for one loaded :class:`distillhub.Dataset`."""
    from distillhub.learners.cnn import encoder_forward

    level = int((ds.card.meta.get("encoder") or {}).get("level") or 0)
    with torch.no_grad():
        enc = encoder_forward(dict(ds.extras), ds.x.float(), level) if level else ds.x.float()
    enc = enc.flatten(1)
    unit = enc / enc.norm(dim=1, keepdim=True).clamp_min(1e-12)
    cos = unit @ unit.T
    k = len(enc)
    energy = torch.linalg.svdvals(enc) ** 2
    return {
        "k": k, "level": level,
        "mean_cosine": float((cos.sum() - cos.trace()) / (k * k - k)) if k > 1 else float("nan"),
        "top_share": float(energy[0] / energy.sum()) if energy.sum() > 0 else float("nan"),
        "label_std": float(ds.y.float().std(0).mean()) if k > 1 else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     epilog="Registered names need the dataset cached or bundled (distillhub pull NAME).")
    parser.add_argument("datasets", nargs="+", help="registered names or dataset folders")
    args = parser.parse_args(argv)
    from distillhub import load
    from distillhub.errors import DistillhubError

    print("| dataset | k | level | mean cosine of encodings | top singular share | label std across instances |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in args.datasets:
        try:
            row = instance_diversity(load(name))
        except DistillhubError as e:
            print(f"instance_diversity: {e}", file=sys.stderr)
            return 2
        print(f"| {name} | {row['k']} | {row['level']} | {row['mean_cosine']:.3f} | {row['top_share']:.3f} "
              f"| {row['label_std']:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
