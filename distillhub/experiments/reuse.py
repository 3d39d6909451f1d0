"""Reusing saved cells: a table re-run with ``--reuse`` takes each cell whose key (dataset, distribution, size,
seed, options) matches a saved row instead of computing it again, and marks it once."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError
from distillhub.evaluate.options import EvalOptions
from distillhub.safeload import read_json

__all__ = ["REUSED", "REUSED_LEGACY", "cell_key", "saved_cell", "saved_rows"]

MAX_RESULTS_BYTES = 16 << 20  # a table's JSON: a few hundred bytes per cell, and the largest grid has a few hundred cells


def saved_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise DistillhubError(f"--reuse: {path} not found (a table's earlier run writes it); run without --reuse once")
    rows = read_json(path, what=f"--reuse: {path}", kind="table's JSON", max_bytes=MAX_RESULTS_BYTES,
                     error=lambda m: DistillhubError(f"{m}; run without --reuse"))
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise DistillhubError(f"--reuse: {path} is not a table's JSON (a list of rows); run without --reuse")
    return rows


def cell_key(cell: dict[str, Any], opts: EvalOptions, dataset: Dataset | None) -> str | None:
    """What a comparison cell's number depends on, hashed: its definition, the cell size, seed and device,
    and the dataset's content (the card's sha256). ``None`` for a dataset without a sha256 (never reused)."""
    sha = None
    if dataset is not None:
        sha = dataset.card.meta.get("sha256")
        if not sha:
            return None
    what = {"cell": cell, "n_learners": opts.n_learners, "n_episodes": opts.n_episodes, "seed": opts.seed,
            "device": opts.device or "cpu", "dataset_sha256": sha}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]


REUSED = "(reused: same cell in the saved results)"


REUSED_LEGACY = "(reused: saved before cell keys; same row, column, size and seed)"


def _marked(note: Any, mark: str) -> str:
    """``note`` with ``mark`` once: a cell reused from results that were themselves reused keeps one mark."""
    text = note if isinstance(note, str) else ""
    for old in (REUSED, REUSED_LEGACY):
        text = text.replace(old, "")
    return " ".join(f"{text} {mark}".split())


def saved_cell(saved: list[dict[str, Any]], key: str | None, label: str, col: str, opts: EvalOptions) -> dict | None:
    """The saved row to copy for a cell, if any: the one with the same :func:`cell_key`; a row saved before
    keys were recorded matches by row, column, cell size and seed (its note says so)."""
    if key is None:
        return None
    for row in saved:
        if row.get("cell_key") == key:
            return {**row, "note": _marked(row.get("note"), REUSED)}
    for row in saved:
        if ("cell_key" not in row and row.get("dataset") == label and row.get("distribution") == col
                and row.get("n_learners") == opts.n_learners and row.get("n_episodes") == opts.n_episodes
                and row.get("seed") == opts.seed):
            return {**row, "cell_key": key,
                    "note": _marked(row.get("note"), REUSED_LEGACY)}
    return None
