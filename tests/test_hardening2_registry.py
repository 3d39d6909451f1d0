"""Hardening, round 2 (issue 37), the registry side: one name parser for every command (class 4), and the
registry's own state (class 7): any cache state (FIFOs, links, files where folders belong, lost cards), a
missing or hostile ``DISTILLHUB_INDEX``, one malformed index card among good ones. Also from the
newcomer's pass: ``list --tag atari`` and ``pull --mirror``.

Each class is held by a property (hypothesis, in the default run): random names built from ``@``, ``/``,
``..``, control characters and real names; random cache states under ``verify``, ``show``, ``list``,
``pull``, ``rm`` and the loader ``eval`` uses, each command finishing within a time bound with exit code
0, 1 (``verify``: a bad entry) or 2 and at most one error line, never a traceback.
"""

from __future__ import annotations

import contextlib
import contextvars
import io
import os
import shutil
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import distillhub as dh
from distillhub.card import parse_card, render_card
from distillhub.cli import main
from distillhub.dataset import CARD_FILE, TENSORS_FILE, sha256_file
from distillhub.errors import DistillhubError, InvalidNameError
from distillhub.registry import cache, load_dataset
from distillhub.registry.index import load_index
from distillhub.registry.names import parse_dataset_ref
from distillhub.registry.ops import remove, verify

BUNDLED = Path(dh.__file__).parent / "data" / "cartpole-2d-k3"
NAME = "distillhub/cp2d-copy"
TIME_BOUND_S = 30.0
FAST = settings(max_examples=20, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _cli(argv: list[str], *, seconds: float = TIME_BOUND_S) -> tuple[int, str, str]:
    """``distillhub ARGV`` in this process, in a thread that must finish within ``seconds``."""
    out, err = io.StringIO(), io.StringIO()
    box: dict[str, Any] = {}
    context = contextvars.copy_context()

    def run() -> None:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                box["rc"] = context.run(main, argv)
            except SystemExit as exc:  # argparse
                box["rc"] = exc.code
            except BaseException as exc:  # noqa: BLE001 - the test reports it
                box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"`distillhub {' '.join(argv)}` did not finish within {seconds} s"
    assert "error" not in box, f"`distillhub {' '.join(argv)}` raised {box.get('error')!r}"
    return box["rc"], out.getvalue(), err.getvalue()


def _clean(rc: int, err: str, argv: list[str], codes: tuple[int, ...] = (0, 2)) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("distillhub: warning")]
    assert rc in codes, (argv, rc, err[-800:])
    assert "Traceback" not in err, (argv, err[-2000:])
    assert len(lines) <= 1, (argv, err[-800:])
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith(f"distillhub {argv[0]}: error: "), (argv, err[-800:])


@pytest.fixture
def index(tmp_path, monkeypatch) -> Path:
    """A private index holding ``distillhub/cp2d-copy``: the bundled 2-D cart-pole in a folder source."""
    www = tmp_path / "www" / "cp2d"
    shutil.copytree(BUNDLED, www)
    card = parse_card((BUNDLED / CARD_FILE).read_text())
    card.meta["name"] = NAME
    card.meta["source"] = {"kind": "folder", "path": str(www)}
    root = tmp_path / "index"
    (root / "distillhub").mkdir(parents=True)
    (root / f"{NAME}.md").write_text(render_card(card))
    monkeypatch.setenv("DISTILLHUB_INDEX", str(root))
    return root


# ------------------------------------------------------------------------------------------ class 4: names
PIECES = ["cp2d-copy", "cartpole-2d-k3", "distillhub", "rl2sl", "hf://", "org", "repo", "1.0.0", "9.9.9", "@", "@",
          "/", "/", "..", ".", "", " ", "\x00", "\n", "\x1b[31m", "\u202e", "\ufeff", "\\", ":", "a" * 300, "é"]
names = st.lists(st.sampled_from(PIECES), min_size=0, max_size=6).map("".join) | st.text(max_size=30)


@settings(max_examples=400, deadline=None, database=None, derandomize=True)
@given(text=names)
def test_the_name_parser_accepts_exactly_one_dataset_name(text):
    """Random names with `@`, `/`, `..`, control characters: a name is accepted only when it round-trips and
    each of its parts is a plain non-empty name (at most one `/`, at most one `@` with a version after it);
    everything else is one InvalidNameError line."""
    try:
        ref = parse_dataset_ref(text)
    except InvalidNameError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 600
        return
    assert str(ref) == text
    body = ref.repo if ref.hf else ref.name
    parts = body.split("/")
    assert len(parts) == 2 if ref.hf else len(parts) <= 2
    assert all(p and p not in (".", "..") for p in parts)
    assert ref.revision is None or (ref.revision and "@" not in ref.revision and ref.revision not in (".", ".."))
    assert not any(c.isspace() or ord(c) < 32 or c in "\x7f\u202e\ufeff\\" for c in text)


@FAST
@given(text=st.lists(st.sampled_from(["cp2d-copy", "distillhub/", "@", "1.0.0", "other", "..", "/", "\n", " ",
                                      "rl2sl/", "hf://a/b"]), min_size=1, max_size=5).map("".join))
def test_every_registry_command_takes_names_through_the_parser(index, isolated_cache, monkeypatch, text):
    """Random names through show, pull, verify, rm and the loader eval uses: each gives a result or one error
    line; `rm` deletes only what the name names exactly (a revision, or all of one dataset's), never more."""
    monkeypatch.setenv("DISTILLHUB_OFFLINE", "1")  # hf:// names are answered from the caches, not the network
    ref = None
    with contextlib.suppress(InvalidNameError):
        ref = parse_dataset_ref(text)
    _fill_cache(isolated_cache)
    for argv in (["show", text], ["verify", text], ["pull", text, "--no-progress"]):
        rc, _, err = _cli(argv)
        _clean(rc, err, argv, (0, 1, 2))
        if ref is None:
            assert rc == 2 and "dataset name" in err
    try:
        load_dataset(text)
    except DistillhubError as exc:
        assert "\n" not in str(exc)
    _fill_cache(isolated_cache)
    before = set(_entries(isolated_cache))
    rc, _, err = _cli(["rm", text])
    _clean(rc, err, ["rm", text])
    gone = before - set(_entries(isolated_cache))
    if gone:
        assert ref is not None and not ref.hf and ref.short == "cp2d-copy" and ref.namespace in (None, "distillhub")
        assert all(p.parent.name == "cp2d-copy" for p in gone)
        if ref.revision is not None:
            assert {p.name for p in gone} == {ref.revision}


def _entries(cache_root: Path) -> list[Path]:
    return sorted(cache_root.glob("datasets/*/*/*"))


def _fill_cache(cache_root: Path, revisions: tuple[str, ...] = ("1.0.0", "other")) -> None:
    for rev in revisions:
        entry = cache_root / "datasets/distillhub/cp2d-copy" / rev
        if not entry.exists():
            shutil.copytree(BUNDLED, entry)


def test_eval_of_an_unknown_version_refuses_as_pull_does(capsys):
    """`eval NAME@9.9.9` exited 0; it now says what `pull NAME@9.9.9` says, for a bundled and a remote name."""
    for name in ("cartpole-2d-k3@9.9.9", "rl2sl/cartpole-2d-k3@9.9.9"):
        rc_pull, _, pull_err = _cli(["pull", name, "--no-progress"])
        rc_eval, _, eval_err = _cli(["eval", name, "--agents", "1", "--episodes", "1", "--no-progress"])
        assert rc_pull == rc_eval == 2
        assert pull_err.split("error: ", 1)[1] == eval_err.split("error: ", 1)[1], (pull_err, eval_err)
        assert "not `9.9.9`" in eval_err
    rc, _, err = _cli(["eval", "distillhub/cartpole-2d-k3/../cartpole-1d-k2", "--agents", "1", "--episodes", "1"])
    assert rc == 2 and "no `..` part" in err


@pytest.mark.parametrize("name", ["cartpole-2d-k3@", "cartpole-2d-k3@@", "@1.0.0", "distillhub//cartpole-2d-k3",
                                  "distillhub/cartpole-2d-k3/../cartpole-1d-k2", "cartpole-2d-k3\n", "hf://org/repo@",
                                  "hf://org", "cart\x1bpole"])
def test_malformed_names_are_refused_by_every_command(name):
    for argv in (["show", name], ["pull", name], ["rm", name], ["verify", name],
                 ["eval", name, "--agents", "1", "--episodes", "1"]):
        rc, _, err = _cli(argv)
        _clean(rc, err, argv)
        assert rc == 2 and ("dataset name" in err or "Hugging Face reference" in err), (argv, err)


def test_rm_with_an_empty_version_removes_nothing(index, isolated_cache):
    _fill_cache(isolated_cache)
    rc, _, err = _cli(["rm", f"{NAME}@"])
    assert rc == 2 and "empty version" in err and len(_entries(isolated_cache)) == 2
    assert [p.name for p in remove(f"{NAME}@other")] == ["other"]
    assert [p.name for p in _entries(isolated_cache)] == ["1.0.0"]


def test_push_to_a_pinned_or_malformed_repo_is_refused(capsys):
    for to in ("hf://org/repo@abc", "hf://org/repo/x", "hf://org/", "https://x/y"):
        rc, _, err = _cli(["push", str(BUNDLED), "--to", to])
        _clean(rc, err, ["push"])
        assert rc == 2, (to, err)


def test_import_name_goes_through_the_parser(tmp_path):
    import torch

    torch.save({"x": torch.zeros(3, 8), "y": torch.zeros(3, 4), "inner_lr": torch.tensor(0.5)}, tmp_path / "f.pt")
    for name in ("a/b/c", "x@1", "../up", "with space"):
        rc, _, err = _cli(["import", str(tmp_path / "f.pt"), "--name", name, "-o", str(tmp_path / "out")])
        assert rc == 2 and not (tmp_path / "out").exists(), (name, err)


# ------------------------------------------------------------------------------------------ class 7: the cache
ENTRY = ["folder", "link", "file", "fifo", "broken-link"]
PART = ["good", "missing", "fifo", "folder", "garbage", "link-good", "broken-link"]
CARD = [*PART, "deep", "huge", "other-sha"]
META = ["good", "missing", "fifo", "folder", "garbage", "deep"]
SIDE = ["none", "folder", "fifo", "file"]

states = st.fixed_dictionaries({
    "entry": st.sampled_from(ENTRY), "tensors": st.sampled_from(PART), "card": st.sampled_from(CARD),
    "meta": st.sampled_from(META), "lock": st.sampled_from(SIDE), "staging": st.sampled_from(SIDE),
    "dataset_folder": st.sampled_from(["folder", "folder", "folder", "link"]),
})


def _put(path: Path, state: str, good: Path | None, elsewhere: Path) -> None:
    """Make ``path`` one of the states of PART/CARD/META (``good`` is a good copy of what belongs there)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
    if state == "good" and good is not None:
        shutil.copy(good, path)
    elif state == "good":  # a good pull record
        path.write_text('{"name": "distillhub/cp2d-copy", "revision": "1.0.0", "source": "folder"}')
    elif state == "fifo":
        os.mkfifo(path)
    elif state == "folder":
        path.mkdir()
    elif state == "garbage":
        path.write_bytes(b"\x00\xff garbage \x80" * 10)
    elif state == "link-good" and good is not None:
        target = elsewhere / f"{path.name}.target"
        shutil.copy(good, target)
        path.symlink_to(target)
    elif state == "broken-link":
        path.symlink_to(elsewhere / "nothing-here")
    elif state == "deep":
        text = "[" * 20_000 + "]" * 20_000
        path.write_text(f"---\n{text}\n---\n" if good is not None else text)
    elif state == "huge":
        path.write_text("---\nx: '" + "a" * (2 << 20) + "'\n---\n")
    elif state == "other-sha":
        card = parse_card(good.read_text())
        card.meta["sha256"] = "0" * 64
        path.write_text(render_card(card))
    # "missing": nothing


def _build(root: Path, state: dict[str, str], tmp: Path) -> Path:
    """A cache holding one entry of NAME in ``state``; returns the entry's path."""
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir(exist_ok=True)
    base = root / "datasets/distillhub/cp2d-copy"
    if state["dataset_folder"] == "link":
        (elsewhere / "cp2d-copy").mkdir()
        base.parent.mkdir(parents=True, exist_ok=True)
        base.symlink_to(elsewhere / "cp2d-copy")
    base.mkdir(parents=True, exist_ok=True)
    entry = base / "1.0.0"
    kind = state["entry"]
    if kind in ("folder", "link"):
        folder = entry if kind == "folder" else elsewhere / "entry"
        folder.mkdir()
        _put(folder / TENSORS_FILE, state["tensors"], BUNDLED / TENSORS_FILE, elsewhere)
        _put(folder / CARD_FILE, state["card"], BUNDLED / CARD_FILE, elsewhere)
        _put(folder / cache.META_FILE, state["meta"], None, elsewhere)
        if kind == "link":
            entry.symlink_to(folder)
    elif kind == "file":
        entry.write_text("not an entry")
    elif kind == "fifo":
        os.mkfifo(entry)
    else:
        entry.symlink_to(elsewhere / "gone")
    for what, where in (("lock", root / "locks/distillhub/cp2d-copy.lock"),
                        ("staging", root / "tmp/distillhub/cp2d-copy/pull-left")):
        where.parent.mkdir(parents=True, exist_ok=True)
        if state[what] == "folder":
            where.mkdir()
        elif state[what] == "fifo":
            os.mkfifo(where)
        elif state[what] == "file":
            where.write_text("x")
    return entry


def _good(state: dict[str, str]) -> bool:
    return (state["entry"] in ("folder", "link") and state["tensors"] in ("good", "link-good")
            and state["card"] in ("good", "link-good"))


@FAST
@given(state=states)
def test_every_registry_command_finishes_on_any_cache_state(index, isolated_cache, tmp_path_factory, state):
    """Random cache states (FIFOs, links, files where folders belong, lost or hostile cards and records, locks
    and staging that are not what they should be): verify, show, list, pull, the loader eval uses and rm each
    finish within the time bound with one line at most; verify says ok exactly for a good entry and never
    "nothing cached" while an entry is there; rm removes a linked entry's link, not what it points to."""
    tmp = tmp_path_factory.mktemp("state")
    root = tmp / "cache"
    os.environ["DISTILLHUB_CACHE"] = str(root)  # the fixture's cache, per example
    entry = _build(root, state, tmp)

    rc, out, err = _cli(["verify"])
    _clean(rc, err, ["verify"], (0, 1, 2))
    if rc != 2:
        assert "nothing cached" not in out, (state, out)
        assert (f"{NAME}@1.0.0: ok" in out) == _good(state), (state, out)
        assert (rc == 0) == _good(state), (state, out)
    rc, out, err = _cli(["verify", NAME])
    _clean(rc, err, ["verify"], (0, 1, 2))
    for argv in (["show", NAME], ["list"]):
        rc, _, err = _cli(argv)
        _clean(rc, err, argv)
        assert rc == 0, (argv, state, err)

    def load() -> None:
        try:
            load_dataset(NAME)
        except DistillhubError as exc:
            assert "\n" not in str(exc)
        except OSError:
            assert state["lock"] == "folder", state  # the lock cannot be taken: the OS's one line

    _bounded(load)
    rc, _, err = _cli(["pull", NAME, "--no-progress"])
    _clean(rc, err, ["pull"])
    if rc == 2 and state["lock"] != "folder":
        assert "pull --force" in err or "cannot" in err or "broken" in err, (state, err)
    rc, _, err = _cli(["pull", NAME, "--no-progress", "--force"])
    _clean(rc, err, ["pull"])
    if state["lock"] != "folder":
        assert rc == 0, (state, err)
        assert bool(verify([NAME])["ok"].all())
    target = entry.resolve() if entry.is_symlink() else None
    rc, _, err = _cli(["rm", NAME])
    _clean(rc, err, ["rm"])
    if rc == 0:
        assert not (entry.exists() or entry.is_symlink())
    if target is not None and target.exists() and rc == 0 and state["lock"] != "folder":
        assert target.exists()  # what a link pointed to is not ours to delete


def _bounded(fn) -> None:
    t = threading.Thread(target=contextvars.copy_context().run, args=(fn,), daemon=True)
    t.start()
    t.join(TIME_BOUND_S)
    assert not t.is_alive(), "did not finish within the time bound"


def test_verify_reports_a_lost_card_a_fifo_and_a_linked_entry(index, isolated_cache, tmp_path):
    base = isolated_cache / "datasets/distillhub/cp2d-copy"
    shutil.copytree(BUNDLED, base / "lost")
    (base / "lost" / CARD_FILE).unlink()
    shutil.copytree(BUNDLED, base / "fifo")
    (base / "fifo" / CARD_FILE).unlink()
    os.mkfifo(base / "fifo" / CARD_FILE)
    shutil.copytree(BUNDLED, tmp_path / "shared")
    (base / "1.0.0").symlink_to(tmp_path / "shared")
    rc, out, _ = _cli(["verify"])
    assert rc == 1
    assert f"{NAME}@lost: BROKEN: unreadable: README.md is missing" in out
    assert f"{NAME}@fifo: BROKEN: unreadable: README.md is a FIFO" in out
    assert f"{NAME}@1.0.0: ok" in out
    assert [p.name for p in remove(f"{NAME}@1.0.0")] == ["1.0.0"]
    assert (tmp_path / "shared" / TENSORS_FILE).is_file()


# ------------------------------------------------------------------------------------------ class 7: the index
@pytest.mark.parametrize("kind", ["missing", "file", "fifo"])
def test_a_missing_or_non_folder_index_is_one_line(tmp_path, monkeypatch, kind):
    path = tmp_path / "cards"
    if kind == "file":
        path.write_text("x")
    elif kind == "fifo":
        os.mkfifo(path)
    monkeypatch.setenv("DISTILLHUB_INDEX", str(path))
    for argv in (["list"], ["search", "cart"], ["show", "rl2sl/cartpole-2d-k3"], ["pull", "rl2sl/cartpole-2d-k3"]):
        rc, out, err = _cli(argv)
        _clean(rc, err, argv)
        assert rc == 2 and "DISTILLHUB_INDEX" in err and "no dataset matches" not in out, (argv, err)


hostile_cards = st.sampled_from([
    "---\n" + "[" * 20_000 + "]" * 20_000 + "\n---\n", "---\nx: '" + "a" * (2 << 20) + "'\n---\n",
    "no front matter", "---\nname: distillhub/bad\n---\n", "---\n[1, 2]\n---\n", "\x00\xff",
    "---\nsource: {kind: https, files: 5}\n---\n", "FIFO", "FOLDER", "LINK",
]) | st.binary(max_size=200).map(lambda b: b.decode("latin-1"))


@FAST
@given(cards=st.lists(hostile_cards, min_size=1, max_size=4))
def test_malformed_index_cards_are_skipped_with_a_warning(index, cards, caplog):
    """Random hostile cards beside a good one: list shows the good one, pull of the good one works, and the bad
    one asked for by name gives its own error; each is named in one warning."""
    folder = index / "distillhub"
    for p in folder.glob("bad-*"):
        p.unlink() if not p.is_dir() or p.is_symlink() else shutil.rmtree(p)
    for i, text in enumerate(cards):
        path = folder / f"bad-{i}.md"
        if text == "FIFO":
            os.mkfifo(path)
        elif text == "FOLDER":
            path.mkdir()
        elif text == "LINK":
            path.symlink_to(folder / "nowhere")
        else:
            path.write_bytes(text.encode("utf-8", "surrogateescape"))
    caplog.clear()
    t0 = time.monotonic()
    assert NAME in load_index()
    rc, out, err = _cli(["list"])
    assert rc == 0 and NAME in out, err
    rc, out, err = _cli(["pull", NAME, "--no-progress"])
    assert rc == 0, err
    rc, _, err = _cli(["show", "distillhub/bad-0"])
    _clean(rc, err, ["show"])
    assert rc == 2 and "bad-0" in err
    assert time.monotonic() - t0 < TIME_BOUND_S
    assert all(f"bad-{i}.md" in caplog.text for i in range(len(cards))), caplog.text


# ------------------------------------------------------------------------------------------ the newcomer's pass
def test_list_tag_atari_includes_the_bundled_atari_sets():
    rc, out, _ = _cli(["list", "--tag", "atari"])
    assert rc == 0
    for name in ("distillhub/centipede-k10-l4", "distillhub/spaceinvaders-k10-l4", "rl2sl/centipede-k10"):
        assert name in out
    assert "cartpole" not in out
    rc, out, _ = _cli(["list", "--tag", "mujoco"])
    assert all(f"{ns}/{env}-k64" in out for ns in ("distillhub", "rl2sl") for env in ("hopper", "reacher"))
    meta = parse_card((BUNDLED / CARD_FILE).read_text()).meta  # the bundled card and its index card agree
    assert meta["tags"] == load_index()["distillhub/cartpole-2d-k3"].card.meta["tags"] == ["cartpole-2d", "cartpole"]


def test_pull_from_a_mirror_shows_progress_and_says_so(tmp_path, monkeypatch, capsys):
    card = parse_card((BUNDLED / CARD_FILE).read_text())
    card.meta["name"] = "distillhub/cp2d-mirrored"
    card.meta["source"] = {"kind": "https", "files": [
        {"role": role, "url": f"https://example.invalid/cp2d/{f}", "sha256": sha256_file(BUNDLED / f),
         "bytes": (BUNDLED / f).stat().st_size} for role, f in (("tensors", TENSORS_FILE), ("card", CARD_FILE))]}
    (tmp_path / "index/distillhub").mkdir(parents=True)
    (tmp_path / "index/distillhub/cp2d-mirrored.md").write_text(render_card(card))
    shutil.copytree(BUNDLED, tmp_path / "mirror/example.invalid/cp2d")
    monkeypatch.setenv("DISTILLHUB_INDEX", str(tmp_path / "index"))
    rc = main(["pull", "distillhub/cp2d-mirrored", "--mirror", str(tmp_path / "mirror")])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"{TENSORS_FILE}: taken from the mirror, {tmp_path / 'mirror'}" in err
    assert "(from the mirror)" in err  # the progress bar's label
