"""An index entry: a registered dataset's name, its index card and the card's file. The sources and the index
both use it; it imports neither."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from distillhub.card import Card

__all__ = ["IndexEntry"]


@dataclass(frozen=True)
class IndexEntry:
    name: str  # namespace/name
    card: Card
    path: Path

    @property
    def source(self) -> dict[str, Any]:
        return self.card.meta["source"]

    @property
    def version(self) -> str:
        return str(self.card.meta["version"])

    @property
    def revision(self) -> str:
        """The pinned revision: the commit for an hf source, else the card's version."""
        src = self.source
        return str(src.get("revision") or self.version)
