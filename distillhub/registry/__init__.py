"""Finding datasets: bundled names, artifact folders, and the authors' legacy files.

``distillhub.dataset`` and the legacy importer (both import torch) are imported inside
:func:`load_dataset`, so that importing the registry imports neither.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from distillhub.errors import DatasetNotFoundError, did_you_mean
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
    from distillhub.registry.legacy import LEGACY_SUFFIXES, import_legacy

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
    bundled = bundled_path(text)
    if bundled is not None:
        return Dataset.load(bundled)
    from distillhub.registry.index import NAMESPACES, load_index, parse_ref
    from distillhub.registry.ops import pull

    if text.startswith("hf://"):
        return pull(text, mirror=mirror, progress=progress)
    index = load_index()
    ref, _ = parse_ref(text)
    if ref in index or any(f"{ns}/{ref}" in index for ns in NAMESPACES):
        return pull(text, mirror=mirror, progress=progress)  # a cached entry is used without any network
    namespaced = text.startswith(tuple(f"{ns}/" for ns in NAMESPACES))  # `rl2sl/centipede-k1O` is a name, not a path
    if (os.sep in text and not namespaced) or text.endswith(LEGACY_SUFFIXES):
        raise DatasetNotFoundError(f"no such file or folder: {text}", name=text)
    names = bundled_names() + sorted(index)
    raise DatasetNotFoundError(
        f"unknown dataset `{text}`{did_you_mean(text, names)}; `distillhub list` shows the registered ones "
        "(or pass an artifact folder or a .pt file)",
        name=text,
    )
