"""``kind: bundled``: a dataset shipped inside the package (``distillhub/data/<name>/``), read in place."""

from __future__ import annotations

from pathlib import Path

from distillhub.errors import DistillhubError
from distillhub.registry.sources.base import CardSource, Target

__all__ = ["BundledSource"]


class BundledSource(CardSource):
    """``source: {kind: bundled, path: <name under distillhub/data>}``: nothing to fetch, nothing to cache."""

    kind = "bundled"
    required = ("path",)
    in_cache = False

    def cached(self, revision: str | None = None) -> Path | None:
        from distillhub.registry import bundled_path

        return bundled_path(self.spec["path"])

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        """Never called: ``pull`` reads a source that is not :attr:`in_cache` where :meth:`cached` says."""
        raise DistillhubError(f"{self.entry.name} is bundled with distillhub: it is read in place, never fetched")
