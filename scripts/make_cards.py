"""Regenerate the registry index ``cards/`` from the bundled datasets and the authors' published files.

    python scripts/make_cards.py [--reference ../shared/reference/rl-to-sl-2025]

For each published dataset the reference copy is converted once to learn the sha256 of the
resulting ``dataset.safetensors``; the card points at the upstream URL and sha256 (MANIFEST.tsv),
never at the copy, and nothing converted is written into the project.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

from distillhub.card import Card, render_card
from distillhub.dataset import Dataset
from distillhub.registry import bundled_names, bundled_path
from distillhub.registry.legacy import import_legacy

ROOT = Path(__file__).resolve().parents[1]

PAPER = [  # (distiller, encoder or None)
    *[(f"ND_cartpole/distiller_sd_{n}dcp_b{k}.pt", None) for n in range(1, 6) for k in (n + 1, 512)],
    ("Atari/Centipede/fulldistill/distiller_sd_centipede_fulldistill.pt", None),
    *[(f"Atari/Centipede/l{lv}/distiller_sd.pt", f"Atari/Centipede/l{lv}/encoder_sd.pt") for lv in (1, 2, 3)],
    ("Atari/SpaceInvaders/l3/distiller_sd.pt", "Atari/SpaceInvaders/l3/encoder_sd.pt"),
    *[(f"MuJoCo/{env}_b64_state.ckpt", None) for env in
      ("ant", "halfcheetah", "hopper", "humanoid", "humanoidstandup", "inverteddoublependulum", "reacher", "walker2d")],
]


def write(card: Card, name: str) -> Path:
    path = ROOT / "cards" / f"{name}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_card(card), encoding="utf-8")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", type=Path, default=ROOT.parent / "shared/reference/rl-to-sl-2025")
    args = ap.parse_args()
    with open(args.reference / "MANIFEST.tsv") as f:
        manifest = {r["path"]: r for r in csv.DictReader(f, delimiter="\t")}

    for short in bundled_names():
        ds = Dataset.load(bundled_path(short))
        card = ds.card.copy()
        card.meta["name"] = f"distillhub/{short}"
        card.meta["source"] = {"kind": "bundled", "path": short}
        # the dataset card's preview link is relative to its folder; the index card links the bundled file
        card.body = ds.card.body.replace("](preview.png)", f"](../../distillhub/data/{short}/preview.png)")
        print(write(card, card.meta["name"]))

    for distiller, encoder in PAPER:
        ds = import_legacy(args.reference / distiller, encoder=args.reference / encoder if encoder else None)
        with tempfile.TemporaryDirectory() as tmp:
            ds.save(Path(tmp) / "a")
        files = [{"role": "distiller", "url": manifest[distiller]["upstream_url"], "sha256": manifest[distiller]["sha256"],
                  "bytes": int(manifest[distiller]["bytes"])}]
        if encoder:
            files.append({"role": "encoder", "url": manifest[encoder]["upstream_url"], "sha256": manifest[encoder]["sha256"],
                          "bytes": int(manifest[encoder]["bytes"])})
        card = ds.card.copy()
        card.meta["source"] = {"kind": "legacy", "format": "rl2sl-2025", "files": files,
                               "convert": "distillhub pull converts it (torch.load weights_only=True; nothing executed)"}
        # the Use block downloads the authors' file first (pull takes no evaluation options), then evaluates it
        card.body = ds.card.body.replace("distillhub eval " + ds.name,
                                         f"distillhub pull {ds.name}\ndistillhub eval {ds.name}")
        print(write(card, ds.name))


if __name__ == "__main__":
    main()
