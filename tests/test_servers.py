"""The test servers (tests/servers.py) driven by the real huggingface_hub client and by urllib.

huggingface_hub reads HF_ENDPOINT, HF_HUB_OFFLINE, HF_HUB_DISABLE_TELEMETRY and HF_HUB_DISABLE_XET once, at
import (``huggingface_hub.constants``), so these tests pass ``endpoint=`` explicitly everywhere and patch the
constants themselves; the one check of the real ``HF_HUB_OFFLINE=1`` / ``HF_ENDPOINT`` environment runs in a
subprocess.
"""

from __future__ import annotations

import http.client
import json
import os
import re
import socket
import subprocess
import sys
import textwrap
import urllib.error
import urllib.request
from pathlib import Path

import pytest

try:  # `pytest` puts tests/ on sys.path (no tests/__init__.py); `python -m pytest` also puts the project root there
    from servers import FileServer, HubServer, git_blob_oid
except ImportError:  # pragma: no cover - e.g. --import-mode=importlib
    from tests.servers import FileServer, HubServer, git_blob_oid

hf = pytest.importorskip("huggingface_hub")
from huggingface_hub import HfApi, constants, hf_hub_download, snapshot_download
from huggingface_hub.errors import (
    EntryNotFoundError,
    HfHubHTTPError,
    LocalEntryNotFoundError,
    RemoteEntryNotFoundError,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)

REPO = "org/name"
SHA_RE = re.compile(r"^[0-9a-f]{40}$")


@pytest.fixture(autouse=True)
def _hf_env(monkeypatch, tmp_path):
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    # hf_xet (used by upload_folder when installed) writes its logs under HF_XET_CACHE and may send telemetry.
    monkeypatch.setenv("HF_XET_CACHE", str(tmp_path / "xet"))
    monkeypatch.setenv("HF_XET_TELEMETRY_ENABLED", "0")
    # The constants were read at import: patch them too.
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_TELEMETRY", True)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)


@pytest.fixture
def hub():
    with HubServer() as server:
        yield server


@pytest.fixture
def api(hub):
    return HfApi(endpoint=hub.endpoint, token="x")


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "upload"
    d.mkdir()
    (d / "dataset.safetensors").write_bytes(bytes(range(256)) * 12 + b"\x00tail")  # ~3 KB, binary
    (d / "README.md").write_text("---\nlicense: mit\n---\n# A distilled dataset\n")
    return d


def _push(api, folder, message="push"):
    api.create_repo(repo_id=REPO, repo_type="dataset", exist_ok=True)
    return api.upload_folder(folder_path=folder, repo_id=REPO, repo_type="dataset", commit_message=message)


def _download(hub, filename, revision, cache_dir, **kw):
    return hf_hub_download(
        repo_id=REPO, filename=filename, repo_type="dataset", revision=revision, endpoint=hub.endpoint,
        cache_dir=cache_dir, **kw,
    )


# ----------------------------------------------------------------------------------------------- 1. create_repo


def test_create_repo_exist_ok(hub, api):
    url = api.create_repo(repo_id=REPO, repo_type="dataset", exist_ok=True)
    assert url.repo_id == REPO and url.repo_type == "dataset"
    assert url == f"{hub.endpoint}/datasets/{REPO}"
    assert api.create_repo(repo_id=REPO, repo_type="dataset", exist_ok=True).repo_id == REPO  # 409 swallowed
    with pytest.raises(HfHubHTTPError) as exc:
        api.create_repo(repo_id=REPO, repo_type="dataset")
    assert exc.value.response.status_code == 409
    assert hub.requests == [("POST", "/api/repos/create")] * 3
    assert SHA_RE.match(api.repo_info(REPO, repo_type="dataset").sha)  # an empty initial commit
    assert api.list_repo_files(REPO, repo_type="dataset") == []


# ----------------------------------------------------------------------------------------------- 2 + 3. push, pull


def test_upload_folder_then_download_by_sha(hub, api, folder, tmp_path):
    info = _push(api, folder, "first push")
    assert SHA_RE.match(info.oid)
    assert info.commit_url == f"{hub.endpoint}/datasets/{REPO}/commit/{info.oid}"
    assert info.repo_url.repo_id == REPO
    assert hub.head(REPO) == info.oid
    # inline upload: preupload said "regular", so no LFS batch / Xet endpoints were hit
    assert ("POST", f"/api/datasets/{REPO}/preupload/main") in hub.requests
    assert ("POST", f"/api/datasets/{REPO}/commit/main") in hub.requests
    assert all("lfs" not in p and "xet" not in p for _, p in hub.requests)

    cache = tmp_path / "cache"
    for name in ("dataset.safetensors", "README.md"):
        path = _download(hub, name, info.oid, cache)
        assert Path(path).read_bytes() == (folder / name).read_bytes()
        assert f"snapshots/{info.oid}/" in Path(path).as_posix()
    assert hub.files(REPO) == {p.name: p.read_bytes() for p in folder.iterdir()}

    # the blob is stored under its ETag (git blob sha1); a second download by sha makes no request at all
    data = (folder / "dataset.safetensors").read_bytes()
    assert (cache / "datasets--org--name" / "blobs" / git_blob_oid(data)).is_file()
    hub.clear_requests()
    assert Path(_download(hub, "dataset.safetensors", info.oid, cache)).read_bytes() == data
    assert hub.requests == []


def test_download_main_and_local_dir(hub, api, folder, tmp_path):
    info = _push(api, folder)
    path = _download(hub, "dataset.safetensors", "main", tmp_path / "cache")
    assert Path(path).read_bytes() == (folder / "dataset.safetensors").read_bytes()
    refs_main = tmp_path / "cache" / "datasets--org--name" / "refs" / "main"
    assert refs_main.read_text() == info.oid  # X-Repo-Commit was recorded for the branch

    local = tmp_path / "local"
    for revision in (info.oid, "main"):
        path = _download(hub, "README.md", revision, None, local_dir=local)
        assert Path(path) == local / "README.md"
        assert Path(path).read_bytes() == (folder / "README.md").read_bytes()


def test_snapshot_download(hub, api, folder, tmp_path):
    info = _push(api, folder)
    out = snapshot_download(
        repo_id=REPO, repo_type="dataset", revision=info.oid, endpoint=hub.endpoint, cache_dir=tmp_path / "c"
    )
    assert {p.name: p.read_bytes() for p in Path(out).iterdir()} == {p.name: p.read_bytes() for p in folder.iterdir()}


def test_old_commits_still_resolve_and_unchanged_push_is_skipped(hub, api, folder, tmp_path):
    first = _push(api, folder, "v1")
    (folder / "dataset.safetensors").write_bytes(b"version two")
    second = api.upload_folder(folder_path=folder, repo_id=REPO, repo_type="dataset", commit_message="v2")
    assert second.oid != first.oid and SHA_RE.match(second.oid)
    cache = tmp_path / "cache"
    assert Path(_download(hub, "dataset.safetensors", second.oid, cache)).read_bytes() == b"version two"
    assert Path(_download(hub, "dataset.safetensors", "main", cache)).read_bytes() == b"version two"
    old = Path(_download(hub, "dataset.safetensors", first.oid, cache)).read_bytes()
    assert old == bytes(range(256)) * 12 + b"\x00tail"
    assert api.repo_info(REPO, repo_type="dataset", revision=first.oid).sha == first.oid
    assert [c.commit_id for c in api.list_repo_commits(REPO, repo_type="dataset")][:2] == [second.oid, first.oid]
    # The preupload answer carries each file's current oid, so the client drops unchanged files; with nothing
    # left it makes no commit and returns the current head (as against the real Hub).
    hub.clear_requests()
    third = api.upload_folder(folder_path=folder, repo_id=REPO, repo_type="dataset", commit_message="v3")
    assert third.oid == second.oid
    assert ("POST", f"/api/datasets/{REPO}/commit/main") not in hub.requests


def test_upload_folder_uses_xet_pipeline_when_installed(hub, api, folder, monkeypatch):
    # With hf_xet importable, upload_folder goes through huggingface_hub._upload_pipeline (which opens a Xet
    # session even when every file is "regular") instead of create_commit; inline files still need no Xet server.
    from huggingface_hub import _upload_pipeline
    from huggingface_hub.utils._runtime import is_xet_available

    if not is_xet_available():
        pytest.skip("hf_xet not installed")
    calls = []
    real = _upload_pipeline.pipelined_upload
    monkeypatch.setattr(_upload_pipeline, "pipelined_upload", lambda *a, **k: calls.append(1) or real(*a, **k))
    info = _push(api, folder)
    assert calls == [1] and hub.head(REPO) == info.oid


def test_create_commit_path_without_xet(hub, api, folder, tmp_path, monkeypatch):
    # hf_xet installed => upload_folder uses the pipelined uploader; HF_HUB_DISABLE_XET => legacy create_commit.
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_XET", True)
    info = _push(api, folder)
    assert hub.head(REPO) == info.oid
    info2 = api.upload_file(
        path_or_fileobj=b"extra bytes", path_in_repo="sub/dir/extra.bin", repo_id=REPO, repo_type="dataset"
    )
    assert info2.oid != info.oid
    files = sorted(api.list_repo_files(REPO, repo_type="dataset"))
    assert files == ["README.md", "dataset.safetensors", "sub/dir/extra.bin"]
    top = {e.path: type(e).__name__ for e in api.list_repo_tree(REPO, repo_type="dataset")}
    assert top == {"sub": "RepoFolder", "README.md": "RepoFile", "dataset.safetensors": "RepoFile"}
    assert Path(_download(hub, "sub/dir/extra.bin", info2.oid, tmp_path / "c")).read_bytes() == b"extra bytes"
    info3 = api.delete_file("README.md", repo_id=REPO, repo_type="dataset")
    assert "README.md" not in api.list_repo_files(REPO, repo_type="dataset", revision=info3.oid)
    assert "README.md" in api.list_repo_files(REPO, repo_type="dataset", revision=info2.oid)


def test_add_file_helper(hub, api, tmp_path):
    sha = hub.add_file("org/other", "data/x.bin", b"\x01\x02\x03")
    assert SHA_RE.match(sha)
    path = hf_hub_download(
        repo_id="org/other", filename="data/x.bin", repo_type="dataset", revision=sha, endpoint=hub.endpoint,
        cache_dir=tmp_path / "c",
    )
    assert Path(path).read_bytes() == b"\x01\x02\x03"
    sha2 = hub.add_file("org/other", "data/y.bin", b"y")
    assert sha2 != sha and hub.head("org/other") == sha2
    assert hub.files("org/other", revision=sha) == {"data/x.bin": b"\x01\x02\x03"}
    assert api.list_repo_files("org/other", repo_type="dataset") == ["data/x.bin", "data/y.bin"]


def test_persistent_root(tmp_path):
    with HubServer(root=tmp_path / "hub") as hub:
        sha = hub.add_file(REPO, "a.txt", b"persisted")
    with HubServer(root=tmp_path / "hub") as hub:
        assert hub.head(REPO) == sha
        path = _download(hub, "a.txt", sha, tmp_path / "c")
        assert Path(path).read_bytes() == b"persisted"


# ----------------------------------------------------------------------------------------------- 4. repo_info


def test_repo_info_dataset_info_list_files(hub, api, folder):
    info = _push(api, folder)
    assert api.repo_info(REPO, repo_type="dataset").sha == info.oid
    assert api.repo_info(REPO, repo_type="dataset", revision=info.oid).sha == info.oid
    assert api.repo_info(REPO, repo_type="dataset", revision="main").sha == info.oid
    ds = api.dataset_info(REPO, revision=info.oid, files_metadata=True)
    assert ds.id == REPO and ds.sha == info.oid
    sizes = {s.rfilename: s.size for s in ds.siblings}
    assert sizes == {p.name: p.stat().st_size for p in folder.iterdir()}
    files = sorted(api.list_repo_files(REPO, repo_type="dataset", revision=info.oid))
    assert files == ["README.md", "dataset.safetensors"]
    assert [b.target_commit for b in api.list_repo_refs(REPO, repo_type="dataset").branches] == [info.oid]


# ----------------------------------------------------------------------------------------------- 5. errors


def test_unknown_repo_raises_repository_not_found(hub, api, tmp_path):
    with pytest.raises(RepositoryNotFoundError):
        api.repo_info("org/missing", repo_type="dataset")
    with pytest.raises(RepositoryNotFoundError):
        hf_hub_download(
            repo_id="org/missing", filename="README.md", repo_type="dataset", endpoint=hub.endpoint,
            cache_dir=tmp_path / "c",
        )
    with pytest.raises(RepositoryNotFoundError):
        api.upload_file(path_or_fileobj=b"x", path_in_repo="x", repo_id="org/missing", repo_type="dataset")


def test_unknown_revision_raises_revision_not_found(hub, api, folder, tmp_path):
    _push(api, folder)
    for revision in ("no-such-branch", "0" * 40):
        with pytest.raises(RevisionNotFoundError):
            _download(hub, "README.md", revision, tmp_path / "c")
        with pytest.raises(RevisionNotFoundError):
            api.repo_info(REPO, repo_type="dataset", revision=revision)


def test_unknown_file_raises_entry_not_found(hub, api, folder, tmp_path):
    info = _push(api, folder)
    with pytest.raises(EntryNotFoundError) as exc:
        _download(hub, "nope.bin", info.oid, tmp_path / "c")
    assert isinstance(exc.value, RemoteEntryNotFoundError)  # the HTTP flavour (also an HfHubHTTPError)
    assert exc.value.response.status_code == 404
    # the client caches the miss under .no_exist/<X-Repo-Commit>/
    assert (tmp_path / "c" / "datasets--org--name" / ".no_exist" / info.oid / "nope.bin").exists()


# ----------------------------------------------------------------------------------------------- offline


def test_pinned_sha_is_served_from_cache_with_server_stopped(folder, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    with HubServer() as hub:
        api = HfApi(endpoint=hub.endpoint, token="x")
        sha = _push(api, folder).oid
        first = _download(hub, "dataset.safetensors", sha, cache)
        # a download by sha writes no refs/ entry; only a branch download records refs/main -> sha
        assert not (cache / "datasets--org--name" / "refs" / "main").exists()
        assert _download(hub, "dataset.safetensors", "main", cache) == first
        endpoint = hub.endpoint
        seen = len(hub.requests)
    expected = (folder / "dataset.safetensors").read_bytes()
    with pytest.raises(OSError):  # really stopped: nothing listens any more
        socket.create_connection(("127.0.0.1", int(endpoint.rsplit(":", 1)[1])), timeout=1).close()

    # A pinned commit sha already in the cache short-circuits before any HTTP call (offline or not).
    again = hf_hub_download(
        repo_id=REPO, filename="dataset.safetensors", repo_type="dataset", revision=sha, endpoint=endpoint,
        cache_dir=cache,
    )
    assert again == first and Path(again).read_bytes() == expected
    assert len(hub.requests) == seen

    # In-process offline mode: HF_HUB_OFFLINE is read at import, so patch the constant.
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    assert Path(_download(hub, "dataset.safetensors", sha, cache)).read_bytes() == expected
    assert Path(_download(hub, "dataset.safetensors", "main", cache)).read_bytes() == expected  # via refs/main
    with pytest.raises(LocalEntryNotFoundError):
        _download(hub, "README.md", sha, cache)  # never downloaded

    # The real environment variable, in a fresh interpreter (HF_HUB_OFFLINE and HF_ENDPOINT read at import).
    script = textwrap.dedent(
        f"""
        import json, sys
        from huggingface_hub import constants, hf_hub_download
        assert constants.HF_HUB_OFFLINE and constants.ENDPOINT == {endpoint!r}
        out = {{}}
        for rev in ({sha!r}, "main"):
            out[rev] = open(hf_hub_download({REPO!r}, "dataset.safetensors", repo_type="dataset",
                                            revision=rev, cache_dir={str(cache)!r}), "rb").read().hex()
        print(json.dumps(out))
        """
    )
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_ENDPOINT": endpoint, "HF_HUB_DISABLE_TELEMETRY": "1"}
    res = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60,
                         check=False)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out == {sha: expected.hex(), "main": expected.hex()}


def test_stop_is_clean(tmp_path):
    hub = HubServer()
    port = hub.port
    idle = socket.create_connection(("127.0.0.1", port), timeout=5)  # a client that never sends a request
    idle.sendall(b"GET /api/whoami-v2 HTTP/1.1\r\n")  # ...or only half of one
    assert hub.endpoint == f"http://127.0.0.1:{port}"
    assert hub._httpd.server_address[0] == "127.0.0.1"
    hub.stop()
    hub.stop()  # idempotent
    assert not hub._thread.is_alive()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
    try:  # the half-open connection was cut (EOF or RST), not left hanging on a handler thread
        assert idle.recv(100) == b""
    except ConnectionResetError:
        pass
    idle.close()


# ----------------------------------------------------------------------------------------------- FileServer


@pytest.fixture
def served(tmp_path):
    d = tmp_path / "www"
    (d / "sub").mkdir(parents=True)
    payload = os.urandom(200_000)
    (d / "sub" / "blob.bin").write_bytes(payload)
    (tmp_path / "secret.txt").write_text("outside the served directory")
    return d, payload


def test_file_server_get_head_404(served):
    d, payload = served
    with FileServer(d) as fs:
        with urllib.request.urlopen(fs.url("sub/blob.bin"), timeout=5) as r:
            assert r.status == 200
            assert int(r.headers["Content-Length"]) == len(payload)
            assert r.read() == payload
        req = urllib.request.Request(fs.url("sub/blob.bin"), method="HEAD")
        with urllib.request.urlopen(req, timeout=5) as r:
            assert int(r.headers["Content-Length"]) == len(payload)
            assert r.read() == b""
        for missing in ("nope.bin", "sub", "../secret.txt", "%2e%2e/secret.txt", "sub/%2e%2e/%2e%2e/secret.txt"):
            with pytest.raises(urllib.error.HTTPError) as exc:
                urllib.request.urlopen(f"{fs.endpoint}/{missing}", timeout=5)
            assert exc.value.code == 404
        req = urllib.request.Request(fs.url("sub/blob.bin"), headers={"Range": "bytes=1000-"})
        with urllib.request.urlopen(req, timeout=5) as r:
            assert r.status == 206 and r.read() == payload[1000:]
            assert r.headers["Content-Range"] == f"bytes 1000-{len(payload) - 1}/{len(payload)}"
        assert fs.requests[:2] == [("GET", "/sub/blob.bin"), ("HEAD", "/sub/blob.bin")]
        assert fs.request_headers[-1]["Range"] == "bytes=1000-"


def test_file_server_truncation(served):
    d, payload = served
    with FileServer(d, truncate_after=10_000) as fs:
        with urllib.request.urlopen(fs.url("sub/blob.bin"), timeout=5) as r:
            assert int(r.headers["Content-Length"]) == len(payload)  # announces the full size...
            with pytest.raises(http.client.IncompleteRead) as exc:
                r.read()  # ...but the connection closes after 10 000 bytes
        assert exc.value.partial == payload[:10_000]
        fs.truncate_after = None  # "the network is back"
        with urllib.request.urlopen(fs.url("sub/blob.bin"), timeout=5) as r:
            assert r.read() == payload
