"""The local cache of pulled datasets: ``$DISTILLHUB_CACHE/datasets/<namespace>/<name>/<revision>/``.

Entries appear atomically: files are fetched and verified in a staging folder inside the cache
(``tmp/<namespace>/<name>/``, the same file system), then renamed into place, so an interrupted or
failed pull leaves no entry behind.

Everything that writes an entry or its staging holds that entry's lock
(``locks/<namespace>/<name>.lock``, a ``filelock.FileLock`` as huggingface_hub uses): concurrent
pulls of one name take turns, and the second finds the first one's entry. A process killed while
staging (SIGKILL, a power cut) leaves its staging folder behind; since only the lock holder stages,
whoever next holds the lock knows any staging folder of that entry is stale and removes it.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from distillhub.constants import CACHE, XDG_CACHE_HOME, env

__all__ = [
    "cache_root",
    "cached_entries",
    "clean_stale_staging",
    "entries_of",
    "entry_dir",
    "entry_lock",
    "install",
    "read_meta",
    "remove_entry",
    "staging",
]

META_FILE = ".distillhub-pull.json"
MAX_RECORD_BYTES = 1 << 16  # a pull record is a few hundred bytes
LEGACY_STAGING_AGE_S = 3600.0  # `tmp/pull-*` folders of distillhub 0.1.0, which staged without a lock


def cache_root() -> Path:
    """``DISTILLHUB_CACHE``, else ``$XDG_CACHE_HOME/distillhub``, else ``~/.cache/distillhub``."""
    folder = env(CACHE)
    if folder:
        return Path(folder).expanduser()
    base = env(XDG_CACHE_HOME) or Path.home() / ".cache"
    return Path(base) / "distillhub"


def _safe(part: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.+" else "_" for c in part)


def _key(name: str) -> tuple[str, str]:
    ns, _, short = name.rpartition("/")
    return _safe(ns or "local"), _safe(short)


def entry_dir(name: str, revision: str) -> Path:
    """Where ``namespace/name`` at ``revision`` lives in the cache."""
    ns, short = _key(name)
    return cache_root() / "datasets" / ns / short / _safe(revision)


def _lock_path(ns: str, short: str) -> Path:
    return cache_root() / "locks" / ns / f"{short}.lock"


def _staging_root(ns: str, short: str) -> Path:
    return cache_root() / "tmp" / ns / short


@contextmanager
def entry_lock(name: str) -> Iterator[None]:
    """Hold ``namespace/name``'s lock (all its revisions) while writing or reading its cache entries."""
    path = _lock_path(*_key(name))
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(path)):
        yield


@contextmanager
def staging(name: str) -> Iterator[Path]:
    """A fresh staging folder for ``name`` inside the cache; call it holding :func:`entry_lock`."""
    root = _staging_root(*_key(name))
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="pull-", dir=root))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def clean_stale_staging(name: str | None = None, *, held: bool = False, keep: Path | None = None) -> list[Path]:
    """Remove staging folders that no running pull owns; returns what was removed.

    ``name`` with ``held=True``: the caller holds that entry's lock, so every staging folder of it
    (but ``keep``) is stale. Otherwise each entry's lock is tried without waiting, and only the
    entries nobody holds are cleaned. Legacy ``tmp/pull-*`` folders are removed once an hour old.
    """
    tmp = cache_root() / "tmp"
    if not tmp.is_dir():
        return []
    if name is not None:
        keys = [_key(name)]
    else:
        keys = [(p.parent.name, p.name) for p in sorted(tmp.glob("*/*"))
                if p.is_dir() and not p.parent.name.startswith("pull-")]
    removed: list[Path] = []
    for ns, short in keys:
        root = _staging_root(ns, short)
        if not root.is_dir():
            continue
        if held:
            removed += _remove_all(root, keep)
            continue
        lock = _lock_path(ns, short)
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        try:
            with FileLock(str(lock), timeout=0):
                removed += _remove_all(root, keep)
        except Timeout:
            continue  # a pull of this entry is running: its staging is live
        except OSError:
            continue  # its lock is not a file that can be locked (a folder in its place): leave its staging alone
    if name is None:
        now = time.time()
        for p in sorted(tmp.glob("pull-*")):
            try:
                if p.is_dir() and now - p.stat().st_mtime > LEGACY_STAGING_AGE_S:
                    shutil.rmtree(p, ignore_errors=True)
                    removed.append(p)
            except OSError:
                continue
    return removed


def _remove_all(root: Path, keep: Path | None) -> list[Path]:
    removed = []
    for p in sorted(root.iterdir()):
        if keep is not None and p == keep:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def install(folder: Path, dest: Path, meta: dict[str, Any]) -> Path:
    """Move a verified artifact folder to ``dest`` (holding its entry's lock), recording how it was pulled.

    A previous entry at ``dest`` is first renamed into ``folder``'s staging folder, so ``dest`` is
    never half-written and whatever is left by a crash is staging, cleaned by the next run.
    """
    (folder / META_FILE).write_text(json.dumps(meta, indent=1, sort_keys=True))
    dest.parent.mkdir(parents=True, exist_ok=True)
    old = folder.parent / "previous"
    if dest.exists() or dest.is_symlink():
        os.replace(dest, old)
    os.replace(folder, dest)
    if old.is_dir() and not old.is_symlink():
        shutil.rmtree(old, ignore_errors=True)
    else:
        old.unlink(missing_ok=True)
    return dest


def read_meta(entry: Path) -> dict[str, Any]:
    """How an entry was pulled (its record), or ``{}`` where the record is missing or unreadable (a FIFO,
    a huge or malformed file: it is only ever informative)."""
    from distillhub.errors import DistillhubError
    from distillhub.safeload import read_json

    try:
        meta = read_json(entry / META_FILE, kind="pull record", max_bytes=MAX_RECORD_BYTES)
    except DistillhubError:
        return {}
    return meta if isinstance(meta, dict) else {}


def entries_of(base: Path) -> list[Path]:
    """The revision entries under one dataset's folder ``base``: folders, links to them, and whatever else
    stands where an entry belongs (a file, a FIFO, a broken link), so that it can be reported or removed."""
    try:
        return sorted(base.iterdir()) if base.is_dir() else []
    except OSError:
        return []


def cached_entries() -> list[Path]:
    """Every entry of the cache, including broken ones (``verify`` reports what is wrong with them): a
    symbolic link to an entry folder counts, since ``pull`` and ``eval`` use it."""
    root = cache_root() / "datasets"
    if not root.is_dir():
        return []
    try:
        return sorted(root.glob("*/*/*"))
    except OSError:
        return []


def remove_entry(entry: Path) -> None:
    """Delete one cache entry: a folder with what it holds, or a link (never what a link points to) or a
    file standing where an entry belongs."""
    if entry.is_dir() and not entry.is_symlink():
        shutil.rmtree(entry)
    else:
        entry.unlink(missing_ok=True)
