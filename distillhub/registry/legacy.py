"""Import of the paper authors' published files (``torch.save`` dicts) into distillhub artifacts.

The files are read with ``torch.load(weights_only=True)``: tensors and plain containers only,
so a file that would need to execute pickled code is refused, never run.
"""

from __future__ import annotations

import json
import os
import pickle
import zipfile
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from distillhub.dataset import Dataset, sha256_file
from distillhub.envs.tasks import Task, cartpole_task, parse_task
from distillhub.errors import DatasetNotFoundError, InvalidDatasetError, UnsafeFileError

__all__ = ["safe_torch_load", "import_legacy", "known_upstream", "LEGACY_SUFFIXES"]

LEGACY_SUFFIXES = (".pt", ".pth", ".ckpt")


@cache
def _upstream_table() -> dict[str, dict[str, Any]]:
    text = resources.files("distillhub.registry").joinpath("upstream.json").read_text()
    return json.loads(text)["files"]


def known_upstream(sha256: str) -> dict[str, Any] | None:
    """The upstream path and URL of a file the paper's authors published, by its sha256."""
    return _upstream_table().get(sha256)


def safe_torch_load(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Load a flat ``dict[str, Tensor]`` saved by ``torch.save`` without executing any code."""
    path = Path(path)
    if not path.is_file():
        raise DatasetNotFoundError(f"no such file: {path}", name=str(path))
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()
        detail = next((line for line in first if "GLOBAL" in line or "Unsupported" in line), first[0] if first else "")
        raise UnsafeFileError(
            f"{path}: refusing to load, the file would need to execute pickled code ({detail.strip()[:160]}); "
            "only plain tensor dicts are accepted"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as exc:
        raise InvalidDatasetError(f"{path}: not a readable torch file ({str(exc).splitlines()[0][:160]})", field="file") from None
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise InvalidDatasetError(f"{path}: expected a dict of tensors, got {type(obj).__name__}", field="file")
    return obj


def _infer_task(x: torch.Tensor, y: torch.Tensor, path: Path) -> Task:
    if x.dim() == 2 and y.dim() == 2 and x.shape[1] % 4 == 0 and y.shape[1] == x.shape[1] // 2 and x.shape[1] > 0:
        return cartpole_task(x.shape[1] // 4)
    raise InvalidDatasetError(
        f"{path}: cannot infer the task from x {list(x.shape)} and y {list(y.shape)}; pass it explicitly (--task cartpole-3d)",
        field="x",
    )


def import_legacy(
    path: str | os.PathLike,
    *,
    task: Task | str | None = None,
    k: int | None = None,
    name: str | None = None,
    source_url: str | None = None,
) -> Dataset:
    """Convert an authors' N-D cart-pole file into a :class:`Dataset` (not yet saved).

    The task and k are inferred from the tensors unless given; when given they are checked.
    Provenance (source path, sha256, upstream URL when the file is a known published one) is
    recorded in the card.
    """
    path = Path(path)
    raw = safe_torch_load(path)
    missing = [key for key in ("x", "y", "inner_lr") if key not in raw]
    if missing:
        raise InvalidDatasetError(
            f"{path}: missing tensor(s) {', '.join(missing)} (found {', '.join(sorted(raw)) or 'none'}); "
            "expected an N-D cart-pole distiller file with x, y and inner_lr",
            field=missing[0],
        )
    x, y, lr = raw["x"].float(), raw["y"].float(), raw["inner_lr"].float().reshape(())
    task = parse_task(task) if isinstance(task, str) else task
    task = task or _infer_task(x, y, path)
    if k is not None and k != x.shape[0]:
        raise InvalidDatasetError(f"{path}: you said k = {k} but `x` holds {x.shape[0]} instances", field="k")
    digest = sha256_file(path)
    upstream = known_upstream(digest)
    url = source_url or (upstream or {}).get("url")
    k_ = int(x.shape[0])
    provenance = {
        "kind": "converted",
        "algorithm": "ppmo (authors' code)",
        "source_path": upstream["path"] if upstream else path.name,
        "source_url": url,
        "source_sha256": digest,
        "converted_by": "distillhub import",
    }
    ds = Dataset.from_tensors(
        x, y, lr, task,
        name=name or (f"rl2sl/{task.name}-k{k_}" if upstream else f"{path.stem}"),
        provenance=provenance,
        description="Published by the authors of 'Distilling Reinforcement Learning into Single-Batch Datasets' (ECAI 2025).",
        tags=[task.name, "rl2sl", "paper"],
    )
    return ds
