"""Registry sources behind one contract (issue 14): every card kind is a class, a new kind is one
class, and the hf source goes through huggingface_hub's own cache and offline switch (against the
Hub-protocol server of tests/servers.py and the real client; no download function is replaced)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from distillhub.card import parse_card, render_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, sha256_file
from distillhub.errors import SourceUnavailableError
from distillhub.plots import PREVIEW_FILE
from distillhub.registry import cache
from distillhub.registry.index import load_index, read_index_card
from distillhub.registry.ops import pull, remove, show
from distillhub.registry.sources import SOURCES, CardSource, Source, Target, copy_verified, source_for

try:
    from clitools import run_cli as _cli
    from servers import HubServer
except ImportError:  # run from the project root as a package
    from tests.clitools import run_cli as _cli
    from tests.servers import HubServer

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "distillhub/data/cartpole-2d-k3"
CARDS = sorted((ROOT / "cards").glob("*/*.md"))


def _index(tmp_path: Path, name: str, source: dict) -> Path:
    """A private index holding one card: the bundled 2-D cart-pole's, named ``name``, its bytes at ``source``."""
    card = parse_card((BUNDLED / CARD_FILE).read_text())
    card.meta["name"] = name
    card.meta["source"] = source
    path = tmp_path / "index" / f"{name}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_card(card))
    return tmp_path / "index"


# ------------------------------------------------------------------------------------------ the contract
@pytest.mark.parametrize("path", CARDS, ids=lambda p: p.relative_to(ROOT / "cards").as_posix())
def test_every_index_card_has_a_source_that_keeps_the_contract(path):
    entry = read_index_card(path, ROOT / "cards")
    source = source_for(entry)
    assert isinstance(source, SOURCES[entry.source["kind"]]) and source.kind == entry.source["kind"]
    for method in ("resolve", "cached", "fetch", "verify"):
        assert callable(getattr(source, method)), method
    target = source.resolve(None, entry.name)
    assert target.name == entry.name and target.sha256 == entry.card.meta["sha256"]
    assert target.revision == entry.revision
    assert source.in_cache == (entry.source["kind"] != "bundled")  # bundled datasets are read in place


def test_the_registry_is_keyed_by_the_cards_source_kind():
    assert list(SOURCES) == ["bundled", "folder", "https", "hf", "legacy"]
    assert all(issubclass(cls, CardSource) and cls.kind == kind for kind, cls in SOURCES.items())


class _CopySource(CardSource):
    """A kind this project does not have: the artifact is copied from ``source.from`` (a folder)."""

    kind = "copy"
    required = ("from",)
    fetched = 0

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        type(self).fetched += 1
        for f in (TENSORS_FILE, CARD_FILE):
            copy_verified(Path(self.spec["from"]) / f, art / f, target.sha256 if f == TENSORS_FILE else None)
        return target


def test_a_new_source_kind_is_one_class(tmp_path, monkeypatch, isolated_cache):
    monkeypatch.setitem(SOURCES, "copy", _CopySource)
    monkeypatch.setenv("DISTILLHUB_INDEX", str(_index(tmp_path, "distillhub/cp2d-copy",
                                                      {"kind": "copy", "from": str(BUNDLED)})))
    source: Source = source_for(load_index()["distillhub/cp2d-copy"])
    assert source.cached() is None
    ds = pull("cp2d-copy", progress=False)
    assert ds.path == cache.entry_dir("distillhub/cp2d-copy", "1.0.0") and ds.path.is_relative_to(isolated_cache)
    assert (ds.path / TENSORS_FILE).read_bytes() == (BUNDLED / TENSORS_FILE).read_bytes()
    assert pull("distillhub/cp2d-copy@1.0.0", progress=False).path == ds.path and _CopySource.fetched == 1
    assert show("cp2d-copy")["cached_path"] == str(ds.path)


def test_a_card_of_an_unregistered_kind_names_the_registered_ones(tmp_path):
    from distillhub.errors import InvalidDatasetError

    index = _index(tmp_path, "distillhub/cp2d-copy", {"kind": "copy", "from": str(BUNDLED)})
    with pytest.raises(InvalidDatasetError, match="one of bundled, folder, https, hf, legacy, got 'copy'"):
        read_index_card(index / "distillhub/cp2d-copy.md", index)


def test_folder_source_pulls_a_local_artifact_relative_to_its_card(tmp_path, monkeypatch):
    shutil.copytree(BUNDLED, tmp_path / "index/distillhub/artifacts/cp2d")
    index = _index(tmp_path, "distillhub/cp2d-folder", {"kind": "folder", "path": "artifacts/cp2d"})
    monkeypatch.setenv("DISTILLHUB_INDEX", str(index))
    ds = pull("cp2d-folder", progress=False)
    assert sha256_file(ds.path / TENSORS_FILE) == sha256_file(BUNDLED / TENSORS_FILE)


# ------------------------------------------------------------------------------------------ hf: the Hub's own cache
@pytest.fixture
def hub(hf_env, monkeypatch):
    """The Hub-protocol server, with huggingface_hub's cache in ``tmp_path`` (the ``hf_env`` fixture)."""
    with HubServer() as server:
        monkeypatch.setenv("HF_ENDPOINT", server.endpoint)
        yield server


def _hf_card(tmp_path, monkeypatch, hub, files=(TENSORS_FILE, CARD_FILE, PREVIEW_FILE)) -> str:
    """An index card of kind hf for ``org/cp2d``, a repo holding the bundled artifact's ``files``."""
    rev = hub.commit_files("org/cp2d", {f: (BUNDLED / f).read_bytes() for f in files})
    monkeypatch.setenv("DISTILLHUB_INDEX", str(_index(tmp_path, "distillhub/cp2d-hf",
                                                      {"kind": "hf", "repo": "org/cp2d", "revision": rev})))
    return rev


def _hub_copies(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "hf-home/hub/datasets--org--cp2d/snapshots").glob(f"*/{TENSORS_FILE}"))


def test_hf_source_fills_huggingface_hubs_cache_and_reads_it_again_without_a_request(hub, tmp_path, monkeypatch,
                                                                                    isolated_cache):
    rev = _hf_card(tmp_path, monkeypatch, hub)
    ds = pull("cp2d-hf", progress=False)
    assert ds.path == cache.entry_dir("distillhub/cp2d-hf", rev)
    assert [p.parent.name for p in _hub_copies(tmp_path)] == [rev]  # no private cache of its own, none left behind
    assert not list(isolated_cache.rglob(".hf-cache"))
    remove("cp2d-hf")
    hub.clear_requests()
    again = pull("cp2d-hf", progress=False)  # a pinned commit in huggingface_hub's cache: no request at all
    assert hub.requests == [] and again.path == ds.path
    assert (again.path / TENSORS_FILE).read_bytes() == (BUNDLED / TENSORS_FILE).read_bytes()


def test_hf_source_offline_reads_huggingface_hubs_cache(hub, tmp_path, monkeypatch, isolated_cache):
    rev = _hf_card(tmp_path, monkeypatch, hub, files=(TENSORS_FILE, CARD_FILE))  # the card links a missing picture
    pull("cp2d-hf", progress=False)
    remove("cp2d-hf")
    repo = f"hf://org/cp2d@{rev}"
    pull(repo, progress=False)  # an hf:// reference outside the index shares the Hub's cache
    pull("hf://org/cp2d", progress=False)  # unpinned: huggingface_hub records where main pointed
    remove("hf://org/cp2d")
    hub.stop()
    # HF_HUB_OFFLINE itself, read by huggingface_hub at import: the CLI, in a fresh process
    offline = {"HF_HUB_OFFLINE": "1", "DISTILLHUB_INDEX": str(tmp_path / "index")}
    assert "distillhub/cp2d-hf" in _cli("pull", "cp2d-hf", "--no-progress", env=offline).stdout
    assert "cartpole-2d-k3" in _cli("pull", repo, "--no-progress", env=offline).stdout
    assert "cartpole-2d-k3" in _cli("pull", "hf://org/cp2d", "--no-progress", env=offline).stdout  # via refs/main
    proc = _cli("pull", "hf://org/other@" + "0" * 40, "--no-progress", env=offline, check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "offline (HF_HUB_OFFLINE/DISTILLHUB_OFFLINE is set)" in proc.stderr and "huggingface_hub's" in proc.stderr
    # and distillhub's own switch, in this process
    monkeypatch.setenv("DISTILLHUB_OFFLINE", "1")
    remove("cp2d-hf")
    assert pull("cp2d-hf", progress=False).k == 3
    with pytest.raises(SourceUnavailableError, match="offline"):
        pull("hf://org/other@" + "0" * 40, progress=False)


def test_a_changed_copy_in_huggingface_hubs_cache_is_downloaded_again(hub, tmp_path, monkeypatch, isolated_cache):
    _hf_card(tmp_path, monkeypatch, hub)
    ds = pull("cp2d-hf", progress=False)
    (copy,) = _hub_copies(tmp_path)
    blob = copy.resolve()
    blob.write_bytes(blob.read_bytes()[:-1] + b"\x00")
    remove("cp2d-hf")
    hub.clear_requests()
    again = pull("cp2d-hf", progress=False)
    assert any(method == "GET" for method, _ in hub.requests)
    assert sha256_file(again.path / TENSORS_FILE) == sha256_file(BUNDLED / TENSORS_FILE) == sha256_file(copy)
    assert again.path == ds.path


# ------------------------------------------------------------------------------------------ startup
REFUSE_TORCH = textwrap.dedent("""
    import importlib.abc, sys
    class Refuse(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("torch", "scipy"):
                raise ImportError(name + " must not be imported")
    sys.meta_path.insert(0, Refuse())
""")


def test_list_search_show_import_neither_torch_nor_scipy():
    script = REFUSE_TORCH + textwrap.dedent("""
        from distillhub.registry.ops import list_datasets, search, show
        assert len(list_datasets()) > 20 and len(search("centipede")) == 5
        assert show("centipede-k10")["meta"]["k"] == 10
        print("ok")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=ROOT,
                          check=False)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


@pytest.mark.parametrize("argv", [["--help"], ["list"], ["search", "centipede"], ["show", "distillhub/cartpole-2d-k3"],
                                  ["distill", "gym", "--help"]])
def test_the_cli_answers_with_torch_and_scipy_unimportable(argv):
    script = REFUSE_TORCH + textwrap.dedent("""
        from distillhub.cli import main
        sys.exit(main(sys.argv[1:]))
    """)
    proc = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True, timeout=120, cwd=ROOT,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    expected = {"--help": "distillhub eval", "list": "distillhub/cartpole-2d-k3", "search": "rl2sl/centipede-k10",
                "show": "cartpole-2d", "distill": "--env"}[argv[0]]
    assert expected in proc.stdout
