"""``kind: bundled``: a dataset shipped inside the package (``distillhub/data/<name>/``), read in place."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from distillhub.errors import DistillhubError, InvalidDatasetError, InvalidNameError
from distillhub.registry.names import parse_dataset_ref
from distillhub.registry.sources.base import CardSource, Target

__all__ = ["NAMESPACE", "BundledSource", "bundled_names", "bundled_path"]


NAMESPACE = "distillhub"


def _data_root() -> Path:
    return Path(str(resources.files("distillhub").joinpath("data")))


def bundled_names() -> list[str]:
    """Names of the datasets shipped inside the package."""
    root = _data_root()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / "dataset.safetensors").is_file())


def bundled_path(name: str) -> Path | None:
    """The package's folder of a bundled dataset (``cartpole-2d-k3``, ``distillhub/cartpole-2d-k3@1.0.0``), or None
    (also for anything that is not one dataset name: ``cartpole-2d-k3/../cartpole-1d-k2`` names no bundled set)."""
    try:
        ref = parse_dataset_ref(name)
    except InvalidNameError:
        return None
    if ref.hf or ref.namespace not in (None, NAMESPACE):
        return None
    path = _data_root() / ref.short
    return path if (path / "dataset.safetensors").is_file() else None


class BundledSource(CardSource):
    """``source: {kind: bundled, path: <name under distillhub/data>}``: nothing to fetch, nothing to cache."""

    kind = "bundled"
    required = ("path",)
    strings = ("path",)
    in_cache = False

    @classmethod
    def check_card(cls, src: dict[str, Any], where: str) -> None:
        super().check_card(src, where)
        try:
            parse_dataset_ref(src["path"], what="field `source.path`", pinned=False)
            ok = "/" not in src["path"]
        except InvalidNameError:
            ok = False
        if not ok:  # a folder name under distillhub/data, never a path out of it
            raise InvalidDatasetError(f"{where}: field `source.path` must name a dataset bundled with distillhub "
                                      f"(such as {', '.join(bundled_names()[:3]) or 'cartpole-2d-k3'}), got "
                                      f"{src['path'][:60]!r}", field="source.path")

    def cached(self, revision: str | None = None) -> Path | None:

        return bundled_path(self.spec["path"])

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        """Never called: ``pull`` reads a source that is not :attr:`in_cache` where :meth:`cached` says."""
        raise DistillhubError(f"{self.entry.name} is bundled with distillhub: it is read in place, never fetched")
