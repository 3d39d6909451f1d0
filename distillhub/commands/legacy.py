"""``distillhub import``: an authors' published file as a distillhub dataset folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from distillhub.commands.base import Command, Parser, add_memory_arg, add_out_folder_arg, check_output_folder, positive


def _import_args(i: Parser) -> None:
    i.add_argument("path", metavar="PATH")
    add_out_folder_arg(i, "output folder (default: ./<name>)", metavar="OUT")
    i.add_argument("--task", help="task, e.g. cartpole-3d (default: inferred from the tensor shapes)")
    i.add_argument("--k", type=positive, help="expected number of instances (checked against the file)")
    i.add_argument("--name", help="dataset name in the card")
    i.add_argument("--source-url", help="upstream URL to record (known published files are recognised by sha256)")
    i.add_argument("--encoder", metavar="ENCODER_PT", help="Atari: the authors' encoder_sd.pt that goes with PATH")
    i.add_argument("--force", action="store_true",
                   help="replace the distillhub dataset already in OUT (its README.md must be a distillhub card; "
                   "other files there are left alone). Without it OUT must be new or empty")
    add_memory_arg(i)


def run_import(args: argparse.Namespace) -> int:
    from distillhub.api import import_legacy  # its arguments checked (types, names without control characters)
    from distillhub.errors import one_line, strip_control
    from distillhub.limits import check_name
    from distillhub.registry.legacy import save_imported

    for value, what in ((args.name, "--name"), (args.out, "-o/--output")):
        if value is not None:
            check_name(value, what)
    inputs = [p for p in (args.path, args.encoder) if p]
    check_output_folder(args.out, inputs=inputs, writes=("dataset.safetensors", "README.md"))
    ds = import_legacy(args.path, task=args.task, k=args.k, name=args.name, source_url=args.source_url,
                       encoder=args.encoder)
    out = Path(args.out) if args.out else Path(strip_control(ds.name).replace("/", "-"))
    check_output_folder(out, inputs=inputs, writes=("dataset.safetensors", "README.md"))
    save_imported(ds, out, force=args.force)
    print(one_line(f"imported {args.path} -> {out} ({ds.name}: {ds.task.name}, k = {ds.k}, "
                   f"inner lr {float(ds.inner_lr):.4g})"))
    return 0


IMPORT = Command(
    "import", help="convert an authors' published .pt file into a distillhub dataset folder",
    description="Convert an authors' legacy file (N-D cart-pole or Atari torch.save dict of x, y, inner_lr, "
    "with --encoder for Atari encoder levels; MuJoCo *_b64_state.ckpt) into an "
    "artifact folder (dataset.safetensors + README.md card with its provenance). The file is read "
    "with weights_only=True: nothing in it is executed.",
    build=_import_args, run=run_import,
)
