"""Sources over real protocols: a plain HTTP file server and a Hub-protocol server driven by the
real huggingface_hub client (no monkeypatched download functions)."""

from __future__ import annotations

import re
import shutil
import socket
from pathlib import Path

import pytest

from distillhub.card import parse_card, render_card
from distillhub.dataset import sha256_file
from distillhub.errors import SourceUnavailableError
from distillhub.registry.ops import pull

try:
    from clitools import run_cli as _cli
except ImportError:  # run from the project root as a package
    from tests.clitools import run_cli as _cli

try:
    from servers import FileServer, HubServer
except ImportError:  # run from the project root as a package
    from tests.servers import FileServer, HubServer

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "distillhub/data/cartpole-2d-k3"


def _index_with(tmp_path: Path, name: str, mutate) -> Path:
    """A private index holding one card derived from a real one."""
    src = ROOT / "cards/rl2sl/cartpole-3d-k4.md"
    card = parse_card(src.read_text())
    card.meta["name"] = name
    mutate(card.meta)
    path = tmp_path / "index" / f"{name}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_card(card))
    return tmp_path / "index"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ----------------------------------------------------------------------------------------- https
@pytest.fixture
def served_reference(reference_dir, tmp_path):
    root = tmp_path / "www"
    (root / "files").mkdir(parents=True)
    shutil.copy(reference_dir / "ND_cartpole/distiller_sd_3dcp_b4.pt", root / "files/cp3d.pt")
    return root


def test_https_legacy_source_pulls_once_then_serves_from_cache(served_reference, tmp_path, monkeypatch, isolated_cache):
    with FileServer(served_reference) as server:
        index = _index_with(tmp_path, "rl2sl/cartpole-3d-k4",
                            lambda m: m["source"]["files"][0].update(url=server.url("files/cp3d.pt")))
        monkeypatch.setenv("DISTILLHUB_INDEX", str(index))
        ds = pull("cartpole-3d-k4", progress=False)
        assert ds.k == 4 and ds.path.is_relative_to(isolated_cache)
        first = list(server.requests)
        assert any(path.endswith("cp3d.pt") for _, path in first)
        again = pull("rl2sl/cartpole-3d-k4@1.0.0", progress=False)
        assert again.path == ds.path and server.requests == first  # no request at all the second time


def test_interrupted_download_leaves_nothing(served_reference, tmp_path, monkeypatch, isolated_cache):
    with FileServer(served_reference, truncate_after=100) as server:
        index = _index_with(tmp_path, "rl2sl/cartpole-3d-k4",
                            lambda m: m["source"]["files"][0].update(url=server.url("files/cp3d.pt")))
        monkeypatch.setenv("DISTILLHUB_INDEX", str(index))
        with pytest.raises(SourceUnavailableError, match="interrupted"):
            pull("rl2sl/cartpole-3d-k4", progress=False)
    assert [p for p in isolated_cache.rglob("*") if p.is_file() and p.parts[len(isolated_cache.parts)] != "locks"] == []


def test_https_artifact_source(tmp_path, monkeypatch):
    www = tmp_path / "www"
    shutil.copytree(BUNDLED, www / "cp2d")
    sha = sha256_file(BUNDLED / "dataset.safetensors")
    with FileServer(www) as server:
        def mutate(m):
            m.update(parse_card((BUNDLED / "README.md").read_text()).meta)
            m["name"] = "distillhub/cp2d-remote"
            m["source"] = {"kind": "https", "files": [
                {"role": "tensors", "url": server.url("cp2d/dataset.safetensors"), "sha256": sha},
                {"role": "card", "url": server.url("cp2d/README.md"), "sha256": sha256_file(BUNDLED / "README.md")}]}
        monkeypatch.setenv("DISTILLHUB_INDEX", str(_index_with(tmp_path, "distillhub/cp2d-remote", mutate)))
        ds = pull("cp2d-remote", progress=False)
    assert (ds.path / "dataset.safetensors").read_bytes() == (BUNDLED / "dataset.safetensors").read_bytes()


def test_unreachable_server_is_one_line(tmp_path):
    port = _free_port()
    index = _index_with(tmp_path, "rl2sl/cartpole-3d-k4",
                        lambda m: m["source"]["files"][0].update(url=f"http://127.0.0.1:{port}/cp3d.pt"))
    proc = _cli("pull", "rl2sl/cartpole-3d-k4", "--no-progress", env={"DISTILLHUB_INDEX": str(index)}, check=False)
    assert proc.returncode == 2 and "cannot reach 127.0.0.1" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


# ----------------------------------------------------------------------------------------- hf
def test_push_then_pull_round_trips_byte_identical(hf_env, tmp_path, isolated_cache):
    with HubServer() as hub:
        env = {**hf_env, "HF_ENDPOINT": hub.endpoint}
        out = _cli("push", str(BUNDLED), "--to", "hf://distillhub-test/cartpole-2d-k3", env=env).stdout
        rev = re.search(r"revision ([0-9a-f]{40})", out).group(1)
        assert hub.head("distillhub-test/cartpole-2d-k3") == rev
        pulled = _cli("pull", f"hf://distillhub-test/cartpole-2d-k3@{rev}", "--no-progress", env=env).stdout
        assert "cartpole-2d-k3" in pulled
        entries = list(isolated_cache.glob("datasets/hf/*/*"))
        assert len(entries) == 1 and entries[0].name == rev
        for f in ("dataset.safetensors", "README.md"):
            assert (entries[0] / f).read_bytes() == (BUNDLED / f).read_bytes(), f
        n = len(hub.requests)
    # the server is gone: a pinned, cached revision still loads, offline too
    _cli("pull", f"hf://distillhub-test/cartpole-2d-k3@{rev}", "--no-progress",
         env={**env, "HF_HUB_OFFLINE": "1"})
    _cli("eval", f"hf://distillhub-test/cartpole-2d-k3@{rev}", "--agents", "2", "--episodes", "2", "--no-progress",
         env={**env, "HF_HUB_OFFLINE": "1"})
    assert n > 0


def test_index_card_with_hf_source(hf_env, tmp_path, monkeypatch):
    with HubServer() as hub:
        rev = hub.commit_files("org/cp2d", {f: (BUNDLED / f).read_bytes() for f in ("dataset.safetensors", "README.md")})
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)

        def mutate(m):
            m.update(parse_card((BUNDLED / "README.md").read_text()).meta)
            m["name"] = "distillhub/cp2d-hf"
            m["source"] = {"kind": "hf", "repo": "org/cp2d", "revision": rev}
        monkeypatch.setenv("DISTILLHUB_INDEX", str(_index_with(tmp_path, "distillhub/cp2d-hf", mutate)))
        ds = pull("cp2d-hf", progress=False)
        assert ds.path.name == rev
        hub.clear_requests()
        assert pull(f"distillhub/cp2d-hf@{rev}", progress=False).path == ds.path
        assert hub.requests == []


def test_hf_unknown_repo_and_revision_are_one_line(hf_env):
    with HubServer() as hub:
        hub.commit_files("org/real", {"README.md": b"x"})
        env = {**hf_env, "HF_ENDPOINT": hub.endpoint}
        for ref, msg in [("hf://org/missing@" + "0" * 40, "not found"), ("hf://org/real@" + "1" * 40, "revision")]:
            proc = _cli("pull", ref, "--no-progress", env=env, check=False)
            assert proc.returncode == 2 and msg in proc.stderr, proc.stderr
            assert len(proc.stderr.strip().splitlines()) == 1
