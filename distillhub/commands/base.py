"""What every command shares: the parser, the argument types, ``-o/--output`` and ``--memory-limit``, and the
checks of output paths made before any work runs.

Every command that writes names where with ``-o/--output`` (a file for ``eval``, ``table``, ``curves`` and ``show
--plot``; a folder for ``distill``, ``rl``, ``fidelity``, ``import`` and ``site``); the spellings the commands had
before (``--out``, ``-O``) stay as aliases. An output is checked against every input and what already exists
there (:func:`check_output_file`, :func:`check_output_folder`) before anything is loaded or trained, so a typo
cannot overwrite a dataset or end a long run with an ``OSError``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from distillhub.errors import DistillhubError, OutputPathError, one_line, path_kind

__all__ = ["Command", "Parser", "add_memory_arg", "add_out_folder_arg", "add_output_args", "check_output_file",
           "check_output_folder", "emit", "positive", "seed", "size"]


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

    def parse_args(self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None):  # type: ignore[override]
        """As argparse's, but arguments no parser took are reported by the sub-command they were given to
        (``distillhub eval: error: unrecognized arguments: --foo``), not by the top-level parser."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            self._innermost(ns).error(f"unrecognized arguments: {' '.join(extras)}")
        return ns

    def _innermost(self, ns: argparse.Namespace) -> Parser:
        """The deepest sub-command parser ``ns`` went through (``distillhub distill cartpole``)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices.get(getattr(ns, action.dest, None) or "")
                if isinstance(sub, Parser):
                    return sub._innermost(ns)
        return self

    def error(self, message: str) -> NoReturn:
        self.exit(2, one_line(f"{self.prog}: error: {message} (see `{self.prog} --help`)") + "\n")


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
    """``--format``, ``-o/--output``, ``--no-progress`` and ``--memory-limit``, as ``eval`` and ``table`` take them."""
    from distillhub.evaluate.tables import FORMATS

    p.add_argument("--format", choices=FORMATS, default="table", help="output format (default: table)")
    p.add_argument("-o", "--output", "-O", metavar="FILE", dest="output",
                   help="also write the output to FILE (format from --format; -O is the old spelling)")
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


def add_out_folder_arg(p: argparse.ArgumentParser, help: str, *, metavar: str = "DIR") -> None:
    """``-o/--output DIR`` (dest ``out``; ``--out`` kept as its old spelling): where a command writes its folder."""
    p.add_argument("-o", "--output", "--out", dest="out", metavar=metavar, help=f"{help} (--out is the old spelling)")


def _cache_root() -> Path | None:
    """Where the dataset cache keeps the pulled datasets (``DISTILLHUB_CACHE/datasets``), which no output may touch."""
    try:
        from distillhub.registry.cache import cache_root

        return (cache_root().expanduser() / "datasets").absolute()
    except (DistillhubError, OSError, RuntimeError):
        return None


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is ``folder`` or lies under it (both made absolute, links resolved where they exist)."""
    try:
        a, b = path.resolve(), folder.resolve()
    except (OSError, RuntimeError):
        a, b = path.absolute(), folder.absolute()
    return a == b or b in a.parents


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def _holds_dataset(path: Path) -> bool:
    """Whether ``path`` is a file a dataset is made of (its tensors, its card beside them, an authors' file)."""
    if path.suffix.lower() in (".safetensors", ".pt", ".pth"):
        return True
    return path.name == "README.md" and (path.parent / "dataset.safetensors").exists()


def _check_inputs(out: Path, flag: str, inputs: Sequence[str | os.PathLike], targets: Sequence[Path]) -> None:
    """Refuse ``out`` if writing one of ``targets`` (the paths the command writes: the file itself, or a
    folder's files) would destroy an input: the target is an input, holds one (a folder it replaces), or is an
    existing file inside an input folder. A new file inside an input folder is fine (``curves RUN -o RUN/x.png``)."""
    for given in inputs:
        inp = Path(given).expanduser()
        if not inp.exists():
            continue
        shown = one_line(str(given), limit=200)
        for target in targets:
            if _same_file(target, inp) or _inside(inp, target) or (target.exists() and _inside(target, inp)):
                raise OutputPathError(f"{flag} {out} would overwrite the input {shown} (its {target.name}): name "
                                      "another output", path=str(out))


def _check_parent(out: Path, flag: str) -> None:
    parent = next((q for q in out.absolute().parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OutputPathError(f"cannot write {flag} {out}: {parent} is {path_kind(parent)}, not a folder", path=str(out))
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {flag} {out}: {parent} is not writable", path=str(out))


def check_output_file(path: str | os.PathLike | None, *, inputs: Sequence[str | os.PathLike] = (),
                      flag: str = "--output") -> None:
    """Refuse, before any work is done, an output file that cannot or must not be written: a folder, a device,
    a FIFO or ``/dev/null`` (anything but a file), a file whose folder is a file or read-only, a name too long,
    a file a dataset is made of (``dataset.safetensors``, a card, a ``.pt``), one of ``inputs`` (or a file
    inside an input folder), or anything in the dataset cache."""
    if path is None or path == "":
        return
    from distillhub.limits import check_name

    check_name(str(path), flag)
    p = Path(path).expanduser()
    if p.is_dir():
        raise OutputPathError(f"{flag} {path} is a folder; name a file in it, e.g. {p / 'results.txt'}", path=str(path))
    kind = path_kind(p)
    if kind not in ("a file", "nothing", "a broken symbolic link"):
        raise OutputPathError(f"{flag} {path} is {kind}, not a file: name a file to write, e.g. results.txt",
                              path=str(path))
    if kind == "a file" and _holds_dataset(p):
        raise OutputPathError(f"{flag} {path} is a dataset file; writing a table over it would destroy it: name "
                              "another file", path=str(path))
    _check_inputs(p, flag, inputs, [p])
    cache = _cache_root()
    if cache is not None and _inside(p, cache):
        raise OutputPathError(f"{flag} {path} is inside the dataset cache ({cache}); write it somewhere else",
                              path=str(path))
    _check_parent(p, flag)


def check_output_folder(path: str | os.PathLike | None, *, inputs: Sequence[str | os.PathLike] = (),
                        writes: Sequence[str] = (), flag: str = "--output") -> None:
    """Refuse, before any work is done, an output folder that cannot or must not be written: a file, a device
    or a FIFO where the folder should be, a folder whose files ``writes`` (the names the command writes in it)
    would overwrite one of ``inputs`` or lie in one, or anything in the dataset cache."""
    if path is None or path == "":
        return
    from distillhub.limits import check_name

    check_name(str(path), flag)
    p = Path(path).expanduser()
    kind = path_kind(p)
    if kind not in ("a folder", "nothing"):
        raise OutputPathError(f"{flag} {path} is {kind}, not a folder: name a folder to write into", path=str(path))
    _check_inputs(p, flag, inputs, [p / w for w in writes] or [p])
    cache = _cache_root()
    if cache is not None and _inside(p, cache):
        raise OutputPathError(f"{flag} {path} is inside the dataset cache ({cache}); write it somewhere else",
                              path=str(path))
    _check_parent(p, flag)


def emit(text: str, output: str | None) -> None:
    """Print ``text``, after writing it to ``output`` if given (the file first: a failed write must not
    look like success)."""
    if output:
        out = Path(output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        except OSError as exc:
            raise OutputPathError(f"cannot write --output {out}: {exc.strerror or exc.__class__.__name__}",
                                  path=str(out)) from None
    sys.stdout.write(text)
