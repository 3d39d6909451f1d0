"""Finding datasets: bundled names, artifact folders, and the authors' legacy files.

``distillhub.dataset`` and the legacy importer (both import torch) are imported inside
:func:`load_dataset`, so that importing the registry imports neither.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from distillhub.errors import DatasetNotFoundError, InvalidNameError, did_you_mean
from distillhub.registry.sources.bundled import NAMESPACE, bundled_names, bundled_path

if TYPE_CHECKING:
    from distillhub.dataset import Dataset

__all__ = ["NAMESPACE", "bundled_names", "bundled_path", "load_dataset"]



def load_dataset(name_or_path: str | os.PathLike, *, mirror: str | os.PathLike | None = None,
                 progress: bool = False) -> Dataset:
    """Load a dataset from a bundled name (``cartpole-2d-k3``), a registered name (pulled into the
    cache on first use), ``hf://org/repo@rev``, an artifact folder, or an authors' legacy ``.pt``
    file (converted in memory, safely)."""
    from distillhub.artifact import file_problem
    from distillhub.dataset import Dataset
    from distillhub.registry.index import NAMESPACES, load_index
    from distillhub.registry.legacy import LEGACY_SUFFIXES, import_legacy
    from distillhub.registry.ops import pull
    from distillhub.registry.sources.base import unknown_revision

    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.is_dir():
        return Dataset.load(path)
    if path.is_file():
        if path.suffix in LEGACY_SUFFIXES:
            return import_legacy(path)
        if path.name in ("dataset.safetensors", "README.md"):
            return Dataset.load(path.parent)
        raise DatasetNotFoundError(
            f"{path} is neither a dataset folder nor a legacy .pt file; pass the folder holding dataset.safetensors",
            name=text,
        )
    if path.exists() or path.is_symlink():  # a FIFO, a device, a broken link: say what it is, never open it
        raise DatasetNotFoundError(f"{path} {file_problem(path)}: pass a dataset folder or a .pt file", name=text)
    from distillhub.registry.names import parse_dataset_ref

    namespaced = text.startswith(tuple(f"{ns}/" for ns in NAMESPACES))  # `rl2sl/centipede-k1O` is a name, not a path
    looks_like_path = not text.startswith("hf://") and ((os.sep in text and not namespaced)
                                                       or text.endswith(LEGACY_SUFFIXES))
    try:
        ref = parse_dataset_ref(text)
    except InvalidNameError:
        if looks_like_path:
            raise DatasetNotFoundError(f"no such file or folder: {text}", name=text) from None
        raise
    if ref.hf:
        return pull(text, mirror=mirror, progress=progress)
    bundled = bundled_path(ref.name)
    if bundled is not None and ref.revision is None:
        return Dataset.load(bundled)
    index = load_index()
    candidates = (ref.name, *(f"{ns}/{ref.name}" for ns in NAMESPACES if "/" not in ref.name))
    if any(n in index or n in index.broken for n in candidates):
        return pull(text, mirror=mirror, progress=progress)  # a cached entry is used without any network; a pin is checked
    if bundled is not None:  # pinned, bundled, and not in this index: the pin must be the bundled card's version
        ds = Dataset.load(bundled)
        version = str(ds.card.meta.get("version"))
        if ref.revision != version:
            raise unknown_revision(f"{NAMESPACE}/{ref.short}", version, str(ref.revision), text,
                                   where="bundled with distillhub")
        return ds
    if looks_like_path:
        raise DatasetNotFoundError(f"no such file or folder: {text}", name=text)
    names = bundled_names() + sorted(index)
    raise DatasetNotFoundError(
        f"unknown dataset `{text}`{did_you_mean(text, names)}; `distillhub list` shows the registered ones "
        "(or pass an artifact folder or a .pt file)",
        name=text,
    )
