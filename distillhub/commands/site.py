"""``distillhub site``: the registry as a static web site; build it into a folder, or serve it on 127.0.0.1."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from distillhub.commands.base import Command, Parser
from distillhub.errors import DistillhubError, InvalidArgumentError


def port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number from 0 to 65535, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port number from 0 to 65535, got {v}")
    return v


def _site_args(s: Parser) -> None:
    s.add_argument("-o", "--output", metavar="DIR",
                   help="build the site into DIR (created; an earlier site there is replaced); with --serve, serve it "
                   "from there (default: a temporary folder, removed when the server stops)")
    s.add_argument("--serve", action="store_true", help="after building, serve the site on 127.0.0.1 until Ctrl-C")
    s.add_argument("--port", type=port, metavar="N", help="with --serve: the port (default: 8000; 0: any free port)")
    s.add_argument("--results", metavar="DIR",
                   help="the committed results tables, NAME.md with their .png/.csv/.json (default: eval/results where "
                   "it exists; otherwise the tables page says there is none)")
    s.add_argument("--index", metavar="DIR", help="the index's cards folder (default: the registry's, or DISTILLHUB_INDEX)")
    s.add_argument("--strict", action="store_true",
                   help="exit with code 2 if anything was warned about (a broken card), instead of 0")


def run_site(args: argparse.Namespace) -> int:
    from distillhub.site import build_site, serve_site

    if not args.output and not args.serve:
        raise InvalidArgumentError("name the folder to build the site into (-o DIR), or pass --serve to look at it "
                                   "(e.g. `distillhub site -o site` or `distillhub site --serve`)", argument="--output")
    if args.port is not None and not args.serve:
        raise InvalidArgumentError("--port is where --serve serves the site: add --serve", argument="--port")
    with tempfile.TemporaryDirectory(prefix="distillhub-site-") as tmp:
        out = Path(args.output) if args.output else Path(tmp) / "site"
        report = build_site(out, index=args.index, results=args.results)
        for w in report.warnings:
            print(f"distillhub site: warning: {w}", file=sys.stderr)
        print(report.summary, flush=True)
        if args.strict and report.warnings:
            more = f" (and {len(report.warnings) - 1} more)" if len(report.warnings) > 1 else ""
            raise DistillhubError(f"--strict and {len(report.warnings)} warning(s): {report.warnings[0]}{more}; fix "
                                  "what they name and build again, or build without --strict")
        if args.serve:
            serve_site(out, port=8000 if args.port is None else args.port, announce=lambda s: print(s, flush=True))
            print("stopped")
    return 0


SITE = Command(
    "site", help="build the registry's catalogue as a static web site, or serve it",
    description="Build a static web site from the registry index (cards/), the datasets bundled or cached here and "
    "the committed results tables: an index of every dataset (sortable and filterable), a page per dataset (its card, "
    "preview, results with reference and normalised scores, curves, fidelity, and the commands to pull, evaluate and "
    "cite it) and the results tables. No network, nothing loaded from elsewhere: host the folder anywhere. A "
    "malformed card is listed as broken with its error (exit code 0 with a warning count; 2 with --strict).",
    epilog="examples: distillhub site -o site; distillhub site --serve --port 8000; "
    "distillhub site -o site --results eval/results --strict",
    build=_site_args, run=run_site,
)
