"""Where a registered dataset's bytes live: one class per index card ``source.kind``.

``SOURCES`` maps a card's ``source.kind`` to its class (:mod:`.base` says what each must do);
adding a kind is one :class:`~distillhub.registry.sources.base.CardSource` subclass and its line
here. ``hf://`` references outside the index have their own :class:`HfRepoSource`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from distillhub.registry.sources.base import CardSource, Source, Target
from distillhub.registry.sources.bundled import BundledSource
from distillhub.registry.sources.folder import FolderSource
from distillhub.registry.sources.hf import HfRepoSource, HfSource
from distillhub.registry.sources.https import HttpsSource, LegacySource
from distillhub.registry.sources.transfer import copy_verified, fetch_url, mirror_dir, mirror_path, offline

if TYPE_CHECKING:
    from distillhub.registry.entry import IndexEntry

__all__ = ["SOURCES", "CardSource", "HfRepoSource", "Source", "Target", "copy_verified", "fetch_url", "mirror_dir",
           "mirror_path", "offline", "source_for"]

SOURCES: dict[str, type[CardSource]] = {cls.kind: cls for cls in (BundledSource, FolderSource, HttpsSource, HfSource,
                                                                    LegacySource)}


def source_for(entry: IndexEntry) -> CardSource:
    """The source of an index entry (its card was validated, so its kind is registered)."""
    return SOURCES[entry.source["kind"]](entry)
