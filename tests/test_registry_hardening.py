"""The registry against hostile or unlucky conditions (issue 16): an import target holding someone
else's files, servers that lie about sizes, never end or trickle, pulls killed mid-download,
concurrent pulls of one name, a cached entry rewritten together with its own card, unreachable or
failing Hub servers, special files where a dataset file belongs, and pins to versions that do not exist.

Every error is one line on stderr and exit code 2 (``verify`` exits 1 on a bad entry). The servers
are the real ones of ``tests/servers.py`` on 127.0.0.1, driven by urllib and huggingface_hub.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from distillhub.card import parse_card, render_card
from distillhub.cli import main
from distillhub.dataset import Dataset, sha256_file
from distillhub.errors import SourceUnavailableError
from distillhub.registry.sources import fetch_url

try:
    from servers import FileServer, HubServer
except ImportError:  # run from the project root as a package
    from tests.servers import FileServer, HubServer

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "distillhub/data/cartpole-2d-k3"
NAME = "distillhub/cp2d-remote"
FAST = ["--agents", "2", "--episodes", "2", "--no-progress"]
TENSORS_BYTES = (BUNDLED / "dataset.safetensors").stat().st_size
CARD_BYTES = (BUNDLED / "README.md").stat().st_size


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    """``distillhub ARGV`` in this process, as ``python -m distillhub`` runs it."""
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line_error(rc: int, err: str, text: str, *, code: int = 2) -> None:
    assert rc == code, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert text in err, err


@pytest.fixture
def www(tmp_path) -> Path:
    root = tmp_path / "www"
    shutil.copytree(BUNDLED, root / "cp2d")
    return root


def _index(tmp_path: Path, server: FileServer, monkeypatch) -> Path:
    """A private index with one https entry, the bundled 2-D cart-pole artifact on ``server``, sizes recorded."""
    card = parse_card((BUNDLED / "README.md").read_text())
    card.meta["name"] = NAME
    card.meta["source"] = {"kind": "https", "files": [
        {"role": role, "url": server.url(f"cp2d/{f}"), "sha256": sha256_file(BUNDLED / f),
         "bytes": (BUNDLED / f).stat().st_size}
        for role, f in (("tensors", "dataset.safetensors"), ("card", "README.md"))]}
    path = tmp_path / "index" / f"{NAME}.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_card(card))
    monkeypatch.setenv("DISTILLHUB_INDEX", str(tmp_path / "index"))
    return tmp_path / "index"


def _cached(cache: Path) -> list[Path]:
    return sorted(cache.glob("datasets/*/*/*"))


def _leftovers(cache: Path) -> list[Path]:
    """Whatever a failed or killed pull left in the cache: anything but entries and their lock files."""
    return sorted(p for p in cache.rglob("*") if p.parts[len(cache.parts)] not in ("locks", "datasets")
                  and not p.is_dir() or p.name.startswith("pull-"))


# --------------------------------------------------------------------------------- 1. import -o TARGET
def _legacy(d: Path, seed: int = 0) -> Path:
    g = torch.Generator().manual_seed(seed)
    path = d / f"cp2d-{seed}.pt"
    torch.save({"x": torch.randn(3, 8, generator=g), "y": torch.randn(3, 4, generator=g),
                "inner_lr": torch.tensor(0.5)}, path)
    return path


def _snapshot(root: Path) -> dict[str, bytes | str]:
    if root.is_file():
        return {".": root.read_bytes()}
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else "<dir>")
            for p in sorted(root.rglob("*"))} if root.exists() else {}


def _user_project(d: Path) -> None:
    d.mkdir()
    (d / "README.md").write_text("# My project\n\nNotes nobody else may overwrite.\n")
    (d / "data.csv").write_text("a,b\n1,2\n")


# name -> (make the target under tmp_path, relative target, extra flags, text of the one error line)
IMPORT_TARGETS = {
    "non-empty-folder": (_user_project, "proj", [], "is not empty (it holds README.md, data.csv)"),
    "force-over-a-foreign-readme": (_user_project, "proj", ["--force"], "is not a distillhub dataset card"),
    "force-without-a-card": (lambda d: (d.mkdir(), (d / "dataset.safetensors").write_bytes(b"mine")), "proj",
                             ["--force"], "replaces only a distillhub dataset"),
    "force-readme-is-a-folder": (lambda d: (d.mkdir(), (d / "README.md").mkdir()), "proj", ["--force"],
                                 "README.md is a folder"),
    "onto-a-file": (lambda d: d.write_text("precious"), "proj", [], "is a file, not a folder"),
    "under-a-file": (lambda d: d.write_text("precious"), "proj/sub", [], "is a file, not a folder"),
}


@pytest.mark.parametrize("case", IMPORT_TARGETS)
def test_import_refuses_targets_it_does_not_own(case, tmp_path, capsys):
    make, rel, flags, text = IMPORT_TARGETS[case]
    make(tmp_path / "proj")
    before = _snapshot(tmp_path / "proj")
    rc, _, err = _run(["import", str(_legacy(tmp_path)), "-o", str(tmp_path / rel), *flags], capsys)
    _one_line_error(rc, err, text)
    assert _snapshot(tmp_path / "proj") == before  # nothing overwritten, nothing added


def test_import_force_replaces_only_our_own_dataset(tmp_path, capsys):
    out = tmp_path / "ds"
    out.mkdir()  # an existing empty folder is fine
    assert _run(["import", str(_legacy(tmp_path, 0)), "-o", str(out)], capsys)[0] == 0
    (out / "notes.txt").write_text("mine")
    rc, _, err = _run(["import", str(_legacy(tmp_path, 1)), "-o", str(out)], capsys)
    _one_line_error(rc, err, "--force to replace")
    assert _run(["import", str(_legacy(tmp_path, 1)), "-o", str(out), "--force"], capsys)[0] == 0
    second = torch.load(tmp_path / "cp2d-1.pt", weights_only=True)
    assert torch.equal(Dataset.load(out).x, second["x"])
    assert (out / "notes.txt").read_text() == "mine"


# --------------------------------------------------------------------------------- 3. size cap and deadline
# name -> (server behaviour, environment, text of the one error line)
BAD_SERVERS = {
    "announces-2GB": ({"announce_length": 2_000_000_000, "endless": True}, {},
                      f"announces 2000000000 bytes but the card records {TENSORS_BYTES}"),
    "endless-body": ({"endless": True}, {}, f"the card records {TENSORS_BYTES}, the server sends more"),
    "trickles-past-the-deadline": ({"trickle_s": 0.05}, {"DISTILLHUB_DOWNLOAD_TIMEOUT": "1"},
                                   "did not finish within 1 s"),
}


@pytest.mark.parametrize("case", BAD_SERVERS)
def test_download_stops_at_the_recorded_size_and_the_deadline(case, www, tmp_path, monkeypatch, capsys,
                                                               isolated_cache):
    behaviour, env, text = BAD_SERVERS[case]
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with FileServer(www, **behaviour) as server:
        _index(tmp_path, server, monkeypatch)
        t0 = time.monotonic()
        rc, _, err = _run(["pull", NAME, "--no-progress"], capsys)
        elapsed = time.monotonic() - t0
    _one_line_error(rc, err, text)
    assert elapsed < 10, f"took {elapsed:.1f} s"
    assert _cached(isolated_cache) == [] and _leftovers(isolated_cache) == []


def test_deadline_message_counts_the_bytes_that_arrived(www, tmp_path):
    with FileServer(www, trickle_s=0.02) as server, \
            pytest.raises(SourceUnavailableError, match=rf"within 0.5 s \(([1-9]\d*) of {CARD_BYTES} bytes arrived") as info:
        fetch_url(server.url("cp2d/README.md"), tmp_path / "out", None, deadline=0.5, progress=False)
    assert "DISTILLHUB_DOWNLOAD_TIMEOUT" in str(info.value) and not (tmp_path / "out").exists()


def test_stalled_download_reports_the_bytes_that_arrived(www, tmp_path):
    with FileServer(www, stall_after=798) as server, \
            pytest.raises(SourceUnavailableError, match=f"stalled: nothing for 0.5 s after 798 of {CARD_BYTES} bytes"):
        fetch_url(server.url("cp2d/README.md"), tmp_path / "out", None, timeout=0.5, progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["soon", "0", "-3", "inf", "nan"])
def test_download_timeout_setting_is_checked(value, www, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DISTILLHUB_DOWNLOAD_TIMEOUT", value)
    with FileServer(www) as server:
        _index(tmp_path, server, monkeypatch)
        rc, _, err = _run(["pull", NAME, "--no-progress"], capsys)
    _one_line_error(rc, err, "DISTILLHUB_DOWNLOAD_TIMEOUT must be a positive number of seconds")


# --------------------------------------------------------------------------------- 4. killed pulls
def _env(index: Path, cache: Path) -> dict[str, str]:
    return {**os.environ, "DISTILLHUB_INDEX": str(index), "DISTILLHUB_CACHE": str(cache)}


def _kill_mid_download(index: Path, cache: Path, sig: int) -> None:
    """Start ``pull --force`` in a subprocess, wait until it is writing into its staging folder, then signal it."""
    proc = subprocess.Popen([sys.executable, "-m", "distillhub", "pull", NAME, "--force", "--no-progress"],
                            env=_env(index, cache), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not [p for p in (cache / "tmp").rglob("*") if p.is_file()]:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the pull never started writing"
            time.sleep(0.05)
        proc.send_signal(sig)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()


KILLED = {
    "SIGKILL-then-pull-force": (signal.SIGKILL, ["pull", NAME, "--force", "--no-progress"], None),
    "SIGKILL-then-verify": (signal.SIGKILL, ["verify"], "removed stale staging"),
    "SIGKILL-then-rm": (signal.SIGKILL, ["rm", NAME], "removed "),
    "SIGTERM-then-verify": (signal.SIGTERM, ["verify"], "removed stale staging"),
}


@pytest.mark.parametrize("case", KILLED)
def test_staging_left_by_a_killed_pull_is_cleaned_by_the_next_run(case, www, tmp_path, monkeypatch, capsys,
                                                                   isolated_cache):
    sig, follower, text = KILLED[case]
    with FileServer(www) as server:
        index = _index(tmp_path, server, monkeypatch)
        assert _run(["pull", NAME, "--no-progress"], capsys)[0] == 0
        server.stall_after = 100
        _kill_mid_download(index, isolated_cache, sig)
        assert [p for p in (isolated_cache / "tmp").rglob("*") if p.is_file()], "the kill left no staging to clean"
        server.stall_after = None
        rc, out, err = _run(follower, capsys)
    assert rc == 0, err
    assert text is None or text in out, out
    assert _leftovers(isolated_cache) == []


# --------------------------------------------------------------------------------- 5. concurrent pulls
@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_concurrent_pulls_of_one_name_share_one_entry(www, tmp_path, monkeypatch, isolated_cache, capsys):
    n = 4
    with FileServer(www, gather=n, gather_s=10) as server:  # the first GETs are answered together: the pulls race
        index = _index(tmp_path, server, monkeypatch)
        procs = [subprocess.Popen([sys.executable, "-m", "distillhub", "pull", NAME, "--no-progress"],
                                  env=_env(index, isolated_cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(n)]
        results = [(p.wait(timeout=300), *p.communicate()) for p in procs]
        gets = [path for method, path in server.requests if method == "GET"]
    for rc, out, err in results:
        assert rc == 0, err[-2000:]
        assert f"{NAME}: " in out
    entries = _cached(isolated_cache)
    assert len(entries) == 1
    assert sorted(p.name for p in entries[0].iterdir()) == [".distillhub-pull.json", "README.md", "dataset.safetensors"]
    assert sha256_file(entries[0] / "dataset.safetensors") == sha256_file(BUNDLED / "dataset.safetensors")
    assert sorted(gets) == ["/cp2d/README.md", "/cp2d/dataset.safetensors"]  # one download; the others found it
    assert _leftovers(isolated_cache) == []
    rc, out, _ = _run(["verify"], capsys)
    assert rc == 0 and out.strip() == f"{NAME}@1.0.0: ok"


# --------------------------------------------------------------------------------- 6. cached entry vs the index pin
def _rewrite_with_own_card(entry: Path) -> None:
    """Change ``x`` in a cached entry and rewrite its card's sha256 to match: the entry agrees with itself."""
    tensors = load_file(str(entry / "dataset.safetensors"))
    tensors["x"] = tensors["x"] + 1.0
    save_file(tensors, str(entry / "dataset.safetensors"), metadata={"format": "pt"})
    card = parse_card((entry / "README.md").read_text())
    card.meta["sha256"] = sha256_file(entry / "dataset.safetensors")
    (entry / "README.md").write_text(render_card(card))
    Dataset.load(entry)  # consistent on its own


def test_cached_entry_is_checked_against_the_index_pin(www, tmp_path, monkeypatch, capsys, isolated_cache):
    with FileServer(www) as server:
        _index(tmp_path, server, monkeypatch)
        assert _run(["pull", NAME, "--no-progress"], capsys)[0] == 0
        (entry,) = _cached(isolated_cache)
        _rewrite_with_own_card(entry)
        pin = sha256_file(BUNDLED / "dataset.safetensors")
        for argv in (["pull", NAME, "--no-progress"], ["eval", NAME, *FAST]):
            rc, _, err = _run(argv, capsys)
            _one_line_error(rc, err, f"but the index pins {pin}")
        rc, out, _ = _run(["verify", NAME], capsys)
        assert rc == 1 and f"MISMATCH: expected {pin}" in out
        assert _run(["pull", NAME, "--force", "--no-progress"], capsys)[0] == 0  # the fix the message names
        assert sha256_file(entry / "dataset.safetensors") == pin
        assert _run(["eval", NAME, *FAST], capsys)[0] == 0


# --------------------------------------------------------------------------------- 11. clear failures
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_unreachable_or_failing_hub_is_reported_as_such(tmp_path):
    """Not as "has no file dataset.safetensors": huggingface_hub's LocalEntryNotFoundError (it could not ask the
    server) is a subclass of EntryNotFoundError (the server said no). Both cases run at once: the client retries
    for about 25 s before giving up."""
    ref = "hf://org/cp2d@" + "a" * 40
    with HubServer(fail_status=500) as failing:
        endpoints = {"unreachable": f"http://127.0.0.1:{_free_port()}", "failing-500": failing.endpoint}
        procs = {}
        for case, endpoint in endpoints.items():
            env = {**os.environ, "HF_ENDPOINT": endpoint, "HF_HOME": str(tmp_path / case), "HF_TOKEN": "x",
                   "HF_HUB_DISABLE_TELEMETRY": "1", "DISTILLHUB_CACHE": str(tmp_path / case / "cache")}
            procs[case] = subprocess.Popen([sys.executable, "-m", "distillhub", "pull", ref, "--no-progress"], env=env,
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        results = {case: (p.wait(timeout=300), p.communicate()[1]) for case, p in procs.items()}
    for case, (rc, err) in results.items():
        _one_line_error(rc, err, "could not reach the Hugging Face Hub")
        assert "has no file" not in err, case


def _fifo(p: Path) -> None:
    os.mkfifo(p)


# name -> (which file of the artifact, how to replace it, text of the one error line)
SPECIAL_FILES = {
    "tensors-fifo": ("dataset.safetensors", _fifo, "dataset.safetensors is a FIFO (named pipe), not a regular file"),
    "tensors-folder": ("dataset.safetensors", Path.mkdir, "dataset.safetensors is a folder, not a regular file"),
    "tensors-dev-zero": ("dataset.safetensors", lambda p: p.symlink_to("/dev/zero"),
                         "dataset.safetensors is a link to /dev/zero, a character device, not a regular file"),
    "tensors-broken-link": ("dataset.safetensors", lambda p: p.symlink_to(p.parent / "gone"),
                            "dataset.safetensors is a broken link to"),
    "card-fifo": ("README.md", _fifo, "README.md is a FIFO (named pipe), not a regular file"),
}


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs and /dev/zero")
@pytest.mark.parametrize("case", SPECIAL_FILES)
def test_special_file_in_place_of_a_dataset_file_is_named(case, tmp_path, capsys):
    name, make, text = SPECIAL_FILES[case]
    folder = tmp_path / "ds"
    shutil.copytree(BUNDLED, folder)
    (folder / name).unlink()
    make(folder / name)
    rc, _, err = _run(["eval", str(folder), *FAST], capsys)  # must not block on the FIFO nor read /dev/zero
    _one_line_error(rc, err, text)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")
def test_special_files_as_inputs_and_cache_entries_are_named(www, tmp_path, monkeypatch, capsys, isolated_cache):
    os.mkfifo(tmp_path / "pipe.pt")
    for argv in (["import", str(tmp_path / "pipe.pt"), "-o", str(tmp_path / "out")], ["eval", str(tmp_path / "pipe.pt"), *FAST]):
        rc, _, err = _run(argv, capsys)
        _one_line_error(rc, err, "pipe.pt is a FIFO (named pipe)")
    with FileServer(www) as server:
        _index(tmp_path, server, monkeypatch)
        assert _run(["pull", NAME, "--no-progress"], capsys)[0] == 0
        (entry,) = _cached(isolated_cache)
        (entry / "dataset.safetensors").unlink()
        os.mkfifo(entry / "dataset.safetensors")
        rc, out, _ = _run(["verify"], capsys)
        assert rc == 1 and "BROKEN: unreadable: dataset.safetensors is a FIFO (named pipe)" in out, out
        assert _run(["pull", NAME, "--no-progress"], capsys)[0] == 0  # a pull repairs the entry
        assert sha256_file(entry / "dataset.safetensors") == sha256_file(BUNDLED / "dataset.safetensors")


# argv -> text of the one error line
BOGUS_VERSIONS = {
    ("show", "cartpole-2d-k3@bogus"): "distillhub/cartpole-2d-k3 has version 1.0.0 in the index, not `bogus`",
    ("show", "rl2sl/cartpole-3d-k4@9.9.9"): "not `9.9.9`",
    ("show", "centipede-k10@"): "empty version after `@`",  # refused since issue 37: it names no version
    ("verify", "cartpole-1d-k2@bogus"): "has version 1.0.0 in the index, not `bogus`",
    ("verify", "rl2sl/cartpole-3d-k4@bogus"): "not `bogus`",
    ("rm", "rl2sl/cartpole-3d-k4@bogus"): "not cached",
}


@pytest.mark.parametrize("argv", BOGUS_VERSIONS, ids="-".join)
def test_pins_to_versions_that_do_not_exist_fail(argv, capsys):
    rc, out, err = _run(list(argv), capsys)
    text = BOGUS_VERSIONS[argv]
    if text is None:
        assert rc == 0 and "rl2sl/centipede-k10" in out
    else:
        _one_line_error(rc, err, text)
