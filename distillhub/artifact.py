"""The artifact's file names and the checks on its files, without torch (the registry's listing needs them)."""

from __future__ import annotations

import hashlib
import os
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

__all__ = ["CARD_FILE", "PREVIEW_FILE", "TENSORS_FILE", "file_problem", "save_folder", "sha256_file"]

TENSORS_FILE = "dataset.safetensors"
CARD_FILE = "README.md"
PREVIEW_FILE = "preview.png"
"""The picture of the instances and their labels that a published artifact carries beside its card."""


def file_problem(path: str | os.PathLike) -> str | None:
    """None for a regular file (or a link to one); else what ``path`` is instead, for an error message.

    Checked before a file is opened: a FIFO would block the reader forever and ``/dev/zero`` never ends.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return f"is a broken link to {os.readlink(p)}" if p.is_symlink() else "is missing"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc.__class__.__name__})"
    if stat.S_ISREG(mode):
        return None
    kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "a special file")
    kind += ", not a regular file"
    return f"is a link to {os.path.realpath(p)}, {kind}" if p.is_symlink() else f"is {kind}"


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_folder(path: str | os.PathLike, write: Callable[[Path], Iterable[str]], *, what: str = "artifact") -> Path:
    """Write an artifact folder atomically: ``write(tmp)`` writes its files into a fresh temporary folder beside
    ``path`` and returns their names; each then replaces its namesake in ``path`` (made if need be), so a reader
    never sees half a file, and a failure leaves the old folder as it was. Files of ``path`` that ``write`` does
    not name are kept. A file, device or FIFO where the folder belongs is refused with one line first."""
    from distillhub.errors import DistillhubTypeError, OutputPathError

    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise DistillhubTypeError(f"saving a {what} takes a folder path (str or os.PathLike), got {path!r:.60}",
                                  argument="path")
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"cannot save the {what} to {folder}: it {file_problem(folder) or 'is a file'}; a {what} "
                              "is a folder (name a new one)", path=str(folder))
    parent = next((q for q in folder.absolute().parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OutputPathError(f"cannot save the {what} to {folder}: {parent} is a file, not a folder", path=str(folder))
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        names = list(write(tmp))
        folder.mkdir(exist_ok=True)
        for name in names:
            os.chmod(tmp / name, 0o644)
            os.replace(tmp / name, folder / name)
    finally:
        for p in tmp.glob("*"):
            p.unlink()
        tmp.rmdir()
    return folder
