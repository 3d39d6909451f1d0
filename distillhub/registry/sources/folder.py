"""``kind: folder``: an artifact folder on this machine (a shared drive, a checkout of a dataset repo)."""

from __future__ import annotations

from pathlib import Path

from distillhub.registry.sources.base import CardSource, Target
from distillhub.registry.sources.transfer import copy_verified

__all__ = ["FolderSource"]


class FolderSource(CardSource):
    """``source: {kind: folder, path: DIR}``; a relative ``DIR`` is taken from the card's own folder."""

    kind = "folder"
    required = ("path",)
    strings = ("path",)

    def folder(self) -> Path:
        path = Path(self.spec["path"]).expanduser()
        return path if path.is_absolute() else (self.entry.path.parent / path).resolve()

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        from distillhub.artifact import CARD_FILE, TENSORS_FILE

        folder = self.folder()
        copy_verified(folder / TENSORS_FILE, art / TENSORS_FILE, target.sha256)
        copy_verified(folder / CARD_FILE, art / CARD_FILE, None)
        return target
