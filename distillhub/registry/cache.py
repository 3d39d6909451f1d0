"""The local cache of pulled datasets: ``$DISTILLHUB_CACHE/datasets/<namespace>/<name>/<revision>/``.

Entries appear atomically: files are fetched and verified in a temporary folder inside the
cache, then renamed into place, so an interrupted or failed pull leaves nothing behind.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["cache_root", "entry_dir", "staging", "install", "cached_entries", "read_meta"]

META_FILE = ".distillhub-pull.json"


def cache_root() -> Path:
    """``DISTILLHUB_CACHE``, else ``$XDG_CACHE_HOME/distillhub``, else ``~/.cache/distillhub``."""
    env = os.environ.get("DISTILLHUB_CACHE")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "distillhub"


def _safe(part: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.+" else "_" for c in part)


def entry_dir(name: str, revision: str) -> Path:
    """Where ``namespace/name`` at ``revision`` lives in the cache."""
    ns, _, short = name.rpartition("/")
    return cache_root() / "datasets" / _safe(ns or "local") / _safe(short) / _safe(revision)


@contextmanager
def staging():
    """A temporary folder inside the cache (same file system, so the final rename is atomic)."""
    root = cache_root() / "tmp"
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="pull-", dir=root))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def install(folder: Path, dest: Path, meta: dict[str, Any]) -> Path:
    """Move a verified artifact folder to ``dest`` atomically, recording how it was pulled."""
    (folder / META_FILE).write_text(json.dumps(meta, indent=1, sort_keys=True))
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.exists():
        shutil.rmtree(dest)
    os.replace(folder, dest)
    return dest


def read_meta(entry: Path) -> dict[str, Any]:
    try:
        return json.loads((entry / META_FILE).read_text())
    except (OSError, ValueError):
        return {}


def cached_entries() -> list[Path]:
    root = cache_root() / "datasets"
    if not root.is_dir():
        return []
    return sorted(p for p in root.glob("*/*/*") if (p / "dataset.safetensors").is_file())
