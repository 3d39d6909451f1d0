"""The contract every source keeps, and the common part of the sources an index card names.

``pull`` (``distillhub.registry.ops``) asks a source four things, in this order, and then installs
what it fetched into the cache (``distillhub.registry.cache``):

1. ``resolve``: which cache entry a name (and an optional ``@revision``) fills, and the pin its
   tensors must match; an unknown revision fails here, before any lock or transfer;
2. ``cached``: where a copy already lives (a cache entry, or the package for bundled datasets);
3. ``fetch``: bring the artifact's files into a staging folder, each checked as it is written;
4. ``verify``: check the whole artifact (tensors against the pin, tensors against the card).

``distillhub.dataset`` (which imports torch) is imported inside methods, never at module level,
so that importing the registry does not import torch.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from distillhub.errors import ChecksumError, DatasetNotFoundError, InvalidDatasetError
from distillhub.registry import cache

if TYPE_CHECKING:
    from distillhub.registry.entry import IndexEntry

__all__ = ["CardSource", "Source", "Target", "unknown_revision"]


@dataclass(frozen=True)
class Target:
    """A name resolved by its source: the cache entry a pull fills and what the tensors must hash to."""

    name: str  # as the cache records it: ``rl2sl/centipede-k10``, ``hf://org/repo``
    revision: str | None  # the entry's revision folder; None until a fetch names it (an unpinned ``hf://``)
    sha256: str | None  # the pin of dataset.safetensors; None where only the artifact's own card says it
    label: str  # how errors name it
    record: dict[str, Any] = field(default_factory=dict)  # what a fetch adds to the cache's record (a commit)


class Source(Protocol):
    """Where one dataset's bytes live and how to bring them into the cache (see the module docstring)."""

    @property
    def kind(self) -> str:
        """The index card's ``source.kind`` (``hf`` for ``hf://`` references too)."""
        ...

    @property
    def key(self) -> str:
        """The name its cache entries and their lock live under."""
        ...

    @property
    def in_cache(self) -> bool:
        """False where the artifact is read in place (bundled in the package), never fetched."""
        ...

    def resolve(self, revision: str | None, asked: str) -> Target:
        """The entry to fill for ``asked`` (the user's text) at ``revision``; raise if it cannot be served."""
        ...

    def cached(self, revision: str | None = None) -> Path | None:
        """The folder already holding the artifact at ``revision`` (default: the pinned one), or None."""
        ...

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        """Write the artifact's files into the empty folder ``art`` (``scratch`` holds anything else a
        fetch needs, such as files to convert); return ``target`` with what the fetch learnt."""
        ...

    def verify(self, target: Target, art: Path) -> None:
        """Raise unless the fetched artifact in ``art`` is the one ``target`` pins and loads cleanly."""
        ...


def unknown_revision(name: str, version: str, revision: str, asked: str, *, pinned: str | None = None,
                     where: str = "in the index") -> DatasetNotFoundError:
    """The error for ``name@revision`` where only ``version`` (and the ``pinned`` revision) exists: what
    ``pull`` says, and what every other command that takes a pinned name says with it."""
    have = f"version {version}" + (f" (revision {pinned})" if pinned and pinned != version else "")
    return DatasetNotFoundError(f"{name} has {have} {where}, not `{revision}`; use {name} or {name}@{version}",
                                name=asked)


def check_tensors(art: Path, sha: str, label: str) -> None:
    """Raise :class:`ChecksumError` unless ``art``'s dataset.safetensors hashes to ``sha``."""
    from distillhub.artifact import TENSORS_FILE, sha256_file

    actual = sha256_file(art / TENSORS_FILE)
    if actual != sha:
        raise ChecksumError(f"{label} ({TENSORS_FILE})", sha, actual)


def cache_entry(key: str, revision: str) -> Path | None:
    """The cache entry of ``key`` at ``revision`` when it holds a dataset.safetensors, else None."""
    from distillhub.artifact import TENSORS_FILE

    path = cache.entry_dir(key, revision)
    return path if (path / TENSORS_FILE).is_file() else None


class CardSource(ABC):
    """A source named by an index card's ``source`` mapping; one subclass per ``source.kind``.

    A subclass sets :attr:`kind` and :attr:`required`, may add checks of its card fields in
    :meth:`check_card`, and implements :meth:`fetch`; registering it in
    ``distillhub.registry.sources.SOURCES`` makes cards of its kind valid.
    """

    kind: ClassVar[str]
    required: ClassVar[tuple[str, ...]] = ()  # the fields of ``source`` a card must give
    strings: ClassVar[tuple[str, ...]] = ()  # those of them that must be non-empty strings
    in_cache: ClassVar[bool] = True

    def __init__(self, entry: IndexEntry) -> None:
        self.entry = entry
        self.spec: dict[str, Any] = entry.source
        self.key = entry.name
        self.pin: str = entry.card.meta["sha256"]  # of dataset.safetensors, required in an index card

    @classmethod
    def check_card(cls, src: dict[str, Any], where: str) -> None:
        """Raise :class:`InvalidDatasetError` naming the first missing or malformed field of ``src``."""
        for key in cls.required:
            if key not in src:
                raise InvalidDatasetError(f"{where}: missing required field `source.{key}`", field=f"source.{key}")
            if key in cls.strings and not (isinstance(src[key], str) and src[key].strip() and "\0" not in src[key]):
                raise InvalidDatasetError(f"{where}: field `source.{key}` must be a non-empty string",
                                          field=f"source.{key}")

    def knows(self, revision: str) -> bool:
        """Whether ``name@revision`` names what the index pins: its version, or its pinned revision."""
        return revision in (self.entry.version, self.entry.revision)

    def check_revision(self, revision: str | None, asked: str) -> None:
        """Raise :class:`DatasetNotFoundError` for a ``@revision`` this source does not know."""
        if revision is None or self.knows(revision):
            return
        e = self.entry
        raise unknown_revision(e.name, e.version, revision, asked, pinned=e.revision)

    def resolve(self, revision: str | None, asked: str) -> Target:
        self.check_revision(revision, asked)
        return self.target(revision)

    def target(self, revision: str | None) -> Target:
        """The cache entry for ``revision`` (default: the index's), pinned to the card's sha256."""
        return Target(self.entry.name, revision or self.entry.revision, self.pin, self.entry.name)

    def cached(self, revision: str | None = None) -> Path | None:
        return cache_entry(self.key, revision or self.entry.revision)

    @abstractmethod
    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        """Write the artifact into ``art`` (see :class:`Source`)."""

    def verify(self, target: Target, art: Path) -> None:
        from distillhub.dataset import Dataset

        check_tensors(art, self.pin, target.label)
        Dataset.load(art)  # the tensors against the card, before anything is cached
