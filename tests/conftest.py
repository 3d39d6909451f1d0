"""Shared fixtures: the paper authors' published reference files (never copied into the project)."""

from __future__ import annotations

from pathlib import Path

import pytest

REFERENCE_DIR = Path(__file__).resolve().parents[1].parent / "shared/reference/rl-to-sl-2025"
CARTPOLE_2D_K3 = "ND_cartpole/distiller_sd_2dcp_b3.pt"


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """The authors' published datasets, next to the project (``../shared/reference/rl-to-sl-2025``)."""
    if not (REFERENCE_DIR / CARTPOLE_2D_K3).is_file():
        pytest.skip(f"reference data not found at {REFERENCE_DIR} (the authors' published .pt files)")
    return REFERENCE_DIR


@pytest.fixture(scope="session")
def cartpole2d_k3(reference_dir: Path):
    """The authors' 2-D cart-pole k = 3 file, imported (in memory) as a distillhub Dataset."""
    from distillhub.registry.legacy import import_legacy

    return import_legacy(reference_dir / CARTPOLE_2D_K3)


@pytest.fixture(autouse=True)
def isolated_cache(tmp_path_factory, monkeypatch) -> Path:
    """Every test gets its own empty dataset cache; no mirror or offline switch leaks in from the shell."""
    cache = tmp_path_factory.mktemp("distillhub-cache")
    monkeypatch.setenv("DISTILLHUB_CACHE", str(cache))
    for var in ("DISTILLHUB_MIRROR", "DISTILLHUB_OFFLINE", "HF_HUB_OFFLINE", "DISTILLHUB_INDEX"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    return cache
