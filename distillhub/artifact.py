"""The artifact's file names and the checks on its files, without torch (the registry's listing needs them)."""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

__all__ = ["CARD_FILE", "PREVIEW_FILE", "TENSORS_FILE", "file_problem", "sha256_file"]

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
