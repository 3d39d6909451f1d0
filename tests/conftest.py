"""Shared fixtures: an isolated cache per test, and the paper authors' published files.

The authors' files are never copied into the project. Tests that need them find them through
``DISTILLHUB_MIRROR``, the same variable a user sets for an air-gapped mirror (README, "Air-gapped
mirror"); without it those tests skip with :data:`NEEDS_MIRROR`, so a fresh clone passes on its
own. The variable is read once, here, before :func:`isolated_cache` clears it for every test.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

CARTPOLE_2D_K3 = "ND_cartpole/distiller_sd_2dcp_b3.pt"
NEEDS_MIRROR = ("needs the paper authors' files: set DISTILLHUB_MIRROR to a mirror folder "
                "(README, 'Air-gapped mirror')")
_MIRROR_ENV = os.environ.get("DISTILLHUB_MIRROR") or None  # read at import, before any fixture clears it


def authors_mirror() -> Path | None:
    """The mirror folder ``DISTILLHUB_MIRROR`` named when the session started (absolute), or None."""
    return Path(_MIRROR_ENV).expanduser().resolve() if _MIRROR_ENV else None


def _authors_root(mirror: Path) -> Path | None:
    """The folder of the mirror that holds ``ND_cartpole/``, ``Atari/`` and ``MuJoCo/``.

    A mirror may be laid out as ``<host>/<URL path>`` or by any trailing part of the URL paths
    (``distillhub.registry.sources.mirror_path``); the authors' files share one URL prefix, so the
    folder holding one of them at ``ND_cartpole/...`` holds them all at their upstream paths.
    """
    from distillhub.registry.index import load_index
    from distillhub.registry.sources import mirror_path

    url = load_index()["rl2sl/cartpole-2d-k3"].source["files"][0]["url"]
    found = mirror_path(url, mirror)
    return found.parents[len(Path(CARTPOLE_2D_K3).parts) - 1] if found is not None else None


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """The authors' published files (from ``DISTILLHUB_MIRROR``) at their upstream relative paths,
    e.g. ``reference_dir / "ND_cartpole/distiller_sd_2dcp_b3.pt"``; also usable as ``mirror=``."""
    mirror = authors_mirror()
    if mirror is None:
        pytest.skip(NEEDS_MIRROR)
    root = _authors_root(mirror) if mirror.is_dir() else None
    if root is None:
        pytest.skip(f"DISTILLHUB_MIRROR={_MIRROR_ENV} holds no copy of the authors' {CARTPOLE_2D_K3}: "
                    "point it at a mirror of cards/rl2sl's upstream URLs (README, 'Air-gapped mirror')")
    return root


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


@pytest.fixture
def hf_env(tmp_path, monkeypatch) -> dict[str, str]:
    """huggingface_hub's settings for the CLI's subprocesses, and its cache (read at import into
    ``huggingface_hub.constants``) in ``tmp_path/hf-home/hub`` for this process too: hf sources fill it."""
    constants = pytest.importorskip("huggingface_hub.constants")
    env = {"HF_TOKEN": "test-token", "HF_XET_CACHE": str(tmp_path / "xet"), "HF_XET_TELEMETRY_ENABLED": "0",
           "HF_HUB_DISABLE_TELEMETRY": "1", "HF_HOME": str(tmp_path / "hf-home")}
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf-home/hub"))
    return env
