"""What every command shares: the parser, the argument types, ``--output`` and ``--memory-limit``."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from distillhub.errors import DistillhubError

__all__ = ["Command", "Parser", "add_memory_arg", "add_output_args", "check_output_file", "emit", "positive", "seed", "size"]


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``distillhub eval: error: ... (see --help)``, exit code 2) and
    arguments added on first use: ``build`` runs when the parser parses or formats its help, so
    ``distillhub list`` builds no ``eval`` options and ``distillhub --help`` imports no torch."""

    def __init__(self, *args: Any, build: Callable[[Parser], None] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._build = build

    def _built(self) -> None:
        if self._build is not None:
            build, self._build = self._build, None
            build(self)

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None):  # type: ignore[override]
        self._built()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._built()
        return super().format_help()

    def format_usage(self) -> str:
        self._built()
        return super().format_usage()

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


@dataclass(frozen=True)
class Command:
    """One ``distillhub`` command: its help line and description, ``build`` adding its arguments to its
    parser, and ``run`` doing it (an exit code). ``run`` parses nothing and calls the library."""

    name: str
    help: str
    description: str
    build: Callable[[Parser], None]
    run: Callable[[argparse.Namespace], int]
    epilog: str | None = None

    def add_to(self, commands: argparse._SubParsersAction) -> Parser:
        return commands.add_parser(self.name, help=self.help, description=self.description, epilog=self.epilog,
                                   build=self.build)


def positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if not 0 <= v < 2**64:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2**64), got {v}")
    return v


def size(text: str) -> int:
    from distillhub.limits import parse_size

    try:
        return parse_size(text, what="--memory-limit")
    except DistillhubError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_memory_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--memory-limit", type=size, metavar="SIZE",
                   help="refuse work estimated to need more memory than SIZE, e.g. 8G or 512MiB (default: "
                   "DISTILLHUB_MEMORY_LIMIT, or half of this machine's memory)")


def add_output_args(p: argparse.ArgumentParser) -> None:
    """``--format``, ``--output``, ``--no-progress`` and ``--memory-limit``, as ``eval`` and ``table`` take them."""
    from distillhub.evaluate.tables import FORMATS

    p.add_argument("--format", choices=FORMATS, default="table", help="output format (default: table)")
    p.add_argument("--output", "-O", metavar="FILE", help="also write the output to FILE (format from --format)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_memory_arg(p)


def add_executor_args(p: argparse.ArgumentParser, what: str = "chunks of learners", *, workers: bool = True,
                      auto: bool = False) -> None:
    """``--executor``, ``--ray-address`` and ``--workers``: where the work runs (see :mod:`distillhub.executors`)."""
    g = p.add_argument_group("where it runs")
    g.add_argument("--executor", choices=["local", "ray"], default=None,
                   help=f"run the {what} here (local, the default) or as Ray tasks (ray: a local Ray, or the "
                   "cluster of --ray-address or RAY_ADDRESS); the numbers are the same either way")
    g.add_argument("--ray-address", metavar="ADDRESS",
                   help="a running Ray cluster to use (auto, or ray://HOST:10001 for Ray Client); implies --executor ray")
    if not workers:
        return
    local_default = ("this process and one helper process per other free core, each job on one thread, "
                     "so the numbers do not depend on N or the load" if auto else "one, in this process")
    g.add_argument("--workers", type=positive, metavar="N",
                   help=f"local: run N jobs at once in worker processes (default: {local_default}; 1: in this "
                   "process only); ray without an address: the local Ray's CPUs (default: all)")


def executor_from(args: argparse.Namespace, *, auto: bool = False):
    """The executor ``--executor``/``--ray-address``/``--workers`` name (None: the default, here; with
    ``auto``, the local executor's ``processes="auto"``: this process and helper processes on idle cores)."""
    name, address, workers = getattr(args, "executor", None), getattr(args, "ray_address", None), getattr(args, "workers", None)
    from distillhub.executors import LocalExecutor, get_executor

    if name in (None, "local") and address is None and workers is None:
        return LocalExecutor(processes="auto") if auto else None

    return get_executor(name, address=address, workers=workers)


def check_output_file(path: str | None) -> None:
    """Refuse an ``--output`` that cannot be written before any work is done: a folder, a file whose
    folder is a file, a name too long, a folder that is not writable."""
    if not path:
        return
    from distillhub.errors import OutputPathError
    from distillhub.limits import check_name

    check_name(path, "--output")
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"--output {path} is a folder; name a file in it, e.g. {p / 'results.txt'}", path=path)
    parent = next((q for q in p.absolute().parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OutputPathError(f"cannot write --output {path}: {parent} is a file, not a folder", path=path)
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write --output {path}: {parent} is not writable", path=path)


def emit(text: str, output: str | None) -> None:
    """Print ``text``, after writing it to ``output`` if given (the file first: a failed write must not
    look like success)."""
    if output:
        from distillhub.errors import OutputPathError

        out = Path(output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        except OSError as exc:
            raise OutputPathError(f"cannot write --output {out}: {exc.strerror or exc.__class__.__name__}",
                                  path=str(out)) from None
    sys.stdout.write(text)
