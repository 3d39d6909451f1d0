"""The index: one card per registered dataset in ``cards/<namespace>/<name>.md``.

An index card is a dataset card (same schema as an artifact's README.md) plus a ``source``
mapping saying where the bytes live and their sha256; its ``kind`` picks the class that reads it
(``distillhub.registry.sources.SOURCES``), which also checks the mapping's other fields.
Names are namespaced: ``distillhub/...`` for the project's own datasets, ``rl2sl/...`` for the
paper authors'. An unqualified name resolves to ours first, then to the paper's.
"""

from __future__ import annotations

import logging
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from distillhub.card import parse_card, read_card_text, validate_card
from distillhub.constants import INDEX, env
from distillhub.errors import (
    DatasetNotFoundError,
    DistillhubError,
    InvalidArgumentError,
    InvalidDatasetError,
    InvalidNameError,
    did_you_mean,
    one_line,
    path_kind,
)
from distillhub.registry.entry import IndexEntry
from distillhub.registry.names import check_dataset_name, parse_dataset_ref
from distillhub.registry.sources import SOURCES

__all__ = ["NAMESPACES", "Index", "IndexEntry", "index_dir", "load_index", "parse_ref", "resolve"]

logger = logging.getLogger("distillhub")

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
    """The entry of one index card; :class:`InvalidDatasetError` names what is wrong with it. The file is read
    within :mod:`distillhub.safeload`'s bounds (a FIFO or a 20 MB card is refused unread)."""
    where = str(path)
    card = parse_card(read_card_text(path, source=where), source=where)
    validate_card(card.meta, source=where)
    if "sha256" not in card.meta or not _SHA.match(str(card.meta["sha256"])):
        raise InvalidDatasetError(f"{where}: field `sha256` (of dataset.safetensors) is required in an index card",
                                  field="sha256")
    validate_source(card.meta.get("source"), where)
    name = card.meta["name"]
    try:
        check_dataset_name(name, what=f"{where}: field `name`")
    except InvalidNameError as exc:
        raise InvalidDatasetError(str(exc), field="name") from None
    if "/" not in name:
        raise InvalidDatasetError(f"{where}: field `name` is {name!r}; an index card names NAMESPACE/NAME", field="name")
    if root is not None:
        expected = path.relative_to(root).with_suffix("").as_posix()
        if name != expected:
            raise InvalidDatasetError(f"{where}: field `name` is {name!r} but the card's path says {expected!r}", field="name")
    return IndexEntry(name, card, path)


class Index(dict[str, IndexEntry]):
    """The index's entries by qualified name, and ``broken``: the cards that could not be read, by the name
    their path gives them, with the reason (each was skipped with a warning)."""

    def __init__(self, entries: dict[str, IndexEntry] | None = None, broken: dict[str, str] | None = None) -> None:
        super().__init__(entries or {})
        self.broken: dict[str, str] = dict(broken or {})


def _card_paths(base: Path) -> list[Path]:
    """``<namespace>/<name>.md`` under ``base``, at most :data:`~distillhub.limits.MAX_INDEX_CARDS` of them."""
    from distillhub.limits import MAX_INDEX_CARDS

    paths = []
    for path in base.glob("*/*.md"):
        paths.append(path)
        if len(paths) > MAX_INDEX_CARDS:
            raise InvalidArgumentError(f"the index {base} holds more than {MAX_INDEX_CARDS} cards; point "
                                       f"{INDEX} at a folder of dataset cards (<namespace>/<name>.md)", argument=INDEX)
    return sorted(paths)


def _stamp(paths: list[Path]) -> float:
    """The newest modification time among ``paths`` (a broken link or a vanished file counts as none)."""
    times = []
    for p in paths:
        try:
            times.append(p.stat().st_mtime)
        except OSError:
            try:
                times.append(p.lstat().st_mtime)
            except OSError:
                continue
    return max(times, default=0.0)


@lru_cache(maxsize=4)
def _load(root: str, stamp: float, paths: tuple[str, ...]) -> Index:
    base = Path(root)
    entries: dict[str, IndexEntry] = {}
    broken: dict[str, str] = {}
    for path in map(Path, paths):
        try:
            entry = read_index_card(path, base)
        except DistillhubError as exc:  # one bad card must not hide the others: skipped, and said once
            name = path.relative_to(base).with_suffix("").as_posix()
            broken[name] = str(exc)
            logger.warning("distillhub: warning: skipped an index card: %s", one_line(str(exc), limit=400))
            continue
        entries[entry.name] = entry
    return Index(entries, broken)


def load_index(root: Path | None = None) -> Index:
    """Every readable card of the index, by qualified name; a card that cannot be read is skipped with a
    warning (``broken`` lists them). A ``DISTILLHUB_INDEX`` that is missing or not a folder is an error."""
    if root is None:
        root = index_dir()
        if env(INDEX) and not root.is_dir():
            what = "does not exist" if path_kind(root) == "nothing" else f"is {path_kind(root)}, not a folder"
            raise InvalidArgumentError(f"{INDEX}={root} {what}: point it at a folder of dataset cards "
                                       "(<namespace>/<name>.md), or unset it for the packaged index", argument=INDEX)
    if not root.is_dir():
        return Index()
    paths = _card_paths(root)
    loaded = _load(str(root), _stamp(paths), tuple(map(str, paths)))  # read again when a card changes or comes or goes
    return Index(loaded, loaded.broken)


def parse_ref(ref: str) -> tuple[str, str | None]:
    """``name@rev`` -> (name, rev); ``hf://org/repo@rev`` keeps its scheme. A name that cannot name one
    dataset exactly (``NAME@``, ``a/b/../c``) raises :class:`~distillhub.errors.InvalidNameError`
    (:func:`distillhub.registry.names.parse_dataset_ref`)."""
    parsed = parse_dataset_ref(ref)
    return parsed.name, parsed.revision


def resolve(name: str, index: dict[str, IndexEntry] | None = None) -> IndexEntry:
    """The entry of a qualified or unqualified name (ours first, then the paper's). A name whose card was
    skipped as unreadable raises that card's error."""
    index = load_index() if index is None else index
    broken = index.broken if isinstance(index, Index) else {}
    if name in index:
        return index[name]
    if "/" not in name:
        for ns in NAMESPACES:
            if f"{ns}/{name}" in index:
                return index[f"{ns}/{name}"]
    for candidate in (name, *(f"{ns}/{name}" for ns in NAMESPACES)):
        if candidate in broken:
            raise InvalidDatasetError(f"the index card of {candidate} cannot be read: {broken[candidate]}",
                                      field="<index card>")
    candidates = list(index) + sorted({n.split("/", 1)[1] for n in index})
    raise DatasetNotFoundError(
        f"unknown dataset `{name}`{did_you_mean(name, candidates)}; `distillhub list` shows the registered ones",
        name=name,
    )
