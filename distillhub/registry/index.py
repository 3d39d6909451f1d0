"""The index: one card per registered dataset in ``cards/<namespace>/<name>.md``.

An index card is a dataset card (same schema as an artifact's README.md) plus a ``source``
mapping saying where the bytes live and their sha256; its ``kind`` picks the class that reads it
(``distillhub.registry.sources.SOURCES``), which also checks the mapping's other fields.
Names are namespaced: ``distillhub/...`` for the project's own datasets, ``rl2sl/...`` for the
paper authors'. An unqualified name resolves to ours first, then to the paper's.
"""

from __future__ import annotations

import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from distillhub.card import parse_card, validate_card
from distillhub.constants import INDEX, env
from distillhub.errors import DatasetNotFoundError, InvalidDatasetError, did_you_mean
from distillhub.registry.entry import IndexEntry
from distillhub.registry.sources import SOURCES

__all__ = ["NAMESPACES", "IndexEntry", "index_dir", "load_index", "parse_ref", "resolve"]

NAMESPACES = ("distillhub", "rl2sl")  # resolution order of unqualified names
_SHA = re.compile(r"^[0-9a-f]{64}$")


def index_dir() -> Path:
    """``DISTILLHUB_INDEX``, else the project's ``cards/``, else the copy installed under ``share/``."""
    folder = env(INDEX)
    if folder:
        return Path(folder).expanduser()
    here = Path(__file__).resolve().parents[2] / "cards"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "distillhub" / "cards"


def validate_source(src: Any, where: str) -> None:
    """Check a card's ``source`` mapping: a registered ``kind``, and the fields that kind needs."""
    if not isinstance(src, dict):
        raise InvalidDatasetError(f"{where}: field `source` must be a mapping", field="source")
    kind = src.get("kind")
    if kind not in SOURCES:
        raise InvalidDatasetError(f"{where}: field `source.kind` must be one of {', '.join(SOURCES)}, got {kind!r}",
                                  field="source.kind")
    SOURCES[kind].check_card(src, where)


def read_index_card(path: Path, root: Path | None = None) -> IndexEntry:
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidDatasetError(f"{where}: unreadable card ({exc.__class__.__name__})", field="<file>") from None
    card = parse_card(text, source=where)
    validate_card(card.meta, source=where)
    if "sha256" not in card.meta or not _SHA.match(str(card.meta["sha256"])):
        raise InvalidDatasetError(f"{where}: field `sha256` (of dataset.safetensors) is required in an index card",
                                  field="sha256")
    validate_source(card.meta.get("source"), where)
    name = card.meta["name"]
    if root is not None:
        expected = path.relative_to(root).with_suffix("").as_posix()
        if name != expected:
            raise InvalidDatasetError(f"{where}: field `name` is {name!r} but the card's path says {expected!r}", field="name")
    return IndexEntry(name, card, path)


@lru_cache(maxsize=4)
def _load(root: str, stamp: float) -> dict[str, IndexEntry]:
    base = Path(root)
    entries = {}
    for path in sorted(base.glob("*/*.md")):
        entry = read_index_card(path, base)
        entries[entry.name] = entry
    return entries


def load_index(root: Path | None = None) -> dict[str, IndexEntry]:
    """Every card of the index, by qualified name."""
    root = root or index_dir()
    if not root.is_dir():
        return {}
    stamp = max((p.stat().st_mtime for p in root.glob("*/*.md")), default=0.0)
    return dict(_load(str(root), stamp))


def parse_ref(ref: str) -> tuple[str, str | None]:
    """``name@rev`` -> (name, rev); ``hf://org/repo@rev`` keeps its scheme."""
    body = ref
    if "@" in body:
        body, _, rev = body.rpartition("@")
        return body, rev or None
    return body, None


def resolve(name: str, index: dict[str, IndexEntry] | None = None) -> IndexEntry:
    """The entry of a qualified or unqualified name (ours first, then the paper's)."""
    index = load_index() if index is None else index
    if name in index:
        return index[name]
    if "/" not in name:
        for ns in NAMESPACES:
            if f"{ns}/{name}" in index:
                return index[f"{ns}/{name}"]
    candidates = list(index) + sorted({n.split("/", 1)[1] for n in index})
    raise DatasetNotFoundError(
        f"unknown dataset `{name}`{did_you_mean(name, candidates)}; `distillhub list` shows the registered ones",
        name=name,
    )
