"""Hardening, round 3 (the rest of issue 37): episodes cut by ``--max-steps`` counted and reported, every JSON
that distillhub did not write itself read through :mod:`distillhub.safeload` (run.json, sessions.json, the
ground-truth cache, the references file, the catalogue's results), the Hugging Face card download capped before
it is read, and the picture of a 100,000-wide dataset bounded.

Each bound is held by behaviour and numbers, and by a property (hypothesis, in the default run) where it is a
class: random caps against an uncapped replay for the truncation count, random nesting depths for every JSON
reader touched here.
"""

from __future__ import annotations

import contextlib
import contextvars
import io
import json
import os
import shutil
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import distillhub as dh
from distillhub.cli import main
from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError
from distillhub.registry import load_dataset
from distillhub.registry.ops import pull

try:
    from servers import HubServer
except ImportError:  # run from the project root as a package
    from tests.servers import HubServer

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = Path(dh.__file__).parent / "data" / "cartpole-2d-k3"
TIME_BOUND_S = 60.0
FAST = settings(max_examples=20, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _cli(argv: list[str], *, seconds: float = TIME_BOUND_S) -> tuple[int, str, str]:
    """``distillhub ARGV`` in this process, in a thread that must finish within ``seconds`` (a FIFO read would
    block it forever)."""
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


def _one_error_line(rc: int, err: str, command: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and "Traceback" not in err, (rc, err[-2000:])
    assert len(lines) == 1 and lines[0].startswith(f"distillhub {command}: error: "), err[-2000:]
    return lines[0]


def _within(seconds: float, fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a thread that must end within ``seconds``; its result, or the exception it raised."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - returned to the test
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"{getattr(fn, '__name__', fn)} did not finish within {seconds} s"
    return box.get("error", box.get("value"))


def _deep(depth: int, kind: str = "[") -> str:
    close = {"[": "]", "{": "}"}[kind]
    if kind == "{":
        return '{"a": ' * depth + "1" + close * depth
    return kind * depth + close * depth


# ------------------------------------------------------------------------------------- 1: truncated episodes
def test_eval_says_how_many_episodes_hit_max_steps(capsys):
    """`eval --max-steps 20` on cart-pole: every episode of these learners is cut, the table has a `truncated`
    column and one note line saying so; without --max-steps neither appears."""
    rc, out, err = _cli(["eval", "cartpole-2d-k3", "--agents", "2", "--episodes", "2", "--max-steps", "20",
                         "--no-progress"])
    assert rc == 0, err
    header = out.splitlines()[0].split()
    assert "truncated" in header
    row = out.splitlines()[1].split()
    assert row[header.index("truncated")] == "4" and row[header.index("mean")] == "20.0"
    assert "note: 4 of 4 episodes hit --max-steps 20 (scores of truncated episodes are partial" in out
    rc, out, err = _cli(["eval", "cartpole-2d-k3", "--agents", "2", "--episodes", "2", "--no-progress"])
    assert rc == 0, err
    assert "truncated" not in out.splitlines()[0] and "--max-steps" not in out
    rc, out, err = _cli(["eval", "cartpole-2d-k3", "--agents", "2", "--episodes", "2", "--max-steps", "20",
                         "--no-progress", "--format", "json"])
    rows = json.loads(out[: out.rindex("]") + 1])
    assert rows[0]["truncated"] == 4 and "4 of 4 episodes hit --max-steps 20" in rows[0]["note"]


def test_the_python_api_carries_the_count_per_learner():
    from distillhub.evaluate.core import evaluate

    ds = load_dataset("cartpole-2d-k3")
    capped = evaluate(ds, "lambda", n_learners=6, n_episodes=3, seed=1, max_steps=30)
    assert capped.n_truncated == 18 and capped.truncated.tolist() == [3] * 6 and capped.max_steps == 30
    assert capped.row()["truncated"] == 18 and "18 of 18 episodes hit --max-steps 30" in capped.row()["note"]
    assert "--max-steps" not in capped.note  # the cell's own caveats; row() adds the count's line
    free = evaluate(ds, "lambda", n_learners=6, n_episodes=3, seed=1)
    assert free.n_truncated == 0 and free.row()["truncated"] == 0 and "--max-steps" not in free.row()["note"]
    assert capped.scores.tolist() == [30.0] * 6 and free.scores.min() > 30.0  # these learners balance for long
    df = dh.evaluate(ds, n_learners=6, n_episodes=3, seed=1, max_steps=30)  # the API's table has the column
    assert df["truncated"].tolist() == [18] and df["mean"].tolist() == [30.0]


def test_the_random_agent_row_counts_too():
    from distillhub.evaluate.core import evaluate_random
    from distillhub.tasks import parse_task

    task = parse_task("cartpole-2d")
    short = evaluate_random(task, n_agents=4, n_episodes=5, seed=0, max_steps=3)
    assert short.n_truncated == 20 and short.row()["truncated"] == 20  # no random episode fails in 3 steps
    long = evaluate_random(task, n_agents=4, n_episodes=5, seed=0, max_steps=400)
    assert long.n_truncated == 0 and long.row()["note"] == "uniform random actions"  # all fail long before


class _Linear:
    """A fixed random linear policy per row: episodes of many lengths, deterministic for a seed."""

    def __init__(self, n: int, obs: int, actions: int, seed: int) -> None:
        g = torch.Generator().manual_seed(seed)
        self.w = torch.randn(n, obs, actions, generator=g) * 3.0

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.einsum("nbo,noa->nba", obs, self.w)


@FAST
@given(cap=st.integers(1, 120), seed=st.integers(0, 2**16), dims=st.integers(1, 3))
def test_the_count_is_the_episodes_an_uncapped_replay_plays_past_the_cap(cap, seed, dims):
    """Property: with the same generator, the capped play is the uncapped one up to the cap, so an episode was cut
    exactly when the uncapped replay runs past ``cap`` steps; the returns are the uncapped ones clipped at ``cap``
    (cart-pole earns 1 a step). The count changes no return: ``run_episodes`` gives the very same tensor."""
    from distillhub.evaluate.rollout import play_episodes, run_episodes
    from distillhub.tasks import parse_task

    task = parse_task(f"cartpole-{dims}d")
    n, m = 3, 6
    policy = _Linear(n, task.obs_dim, task.n_actions, seed)

    def play(max_steps):
        env = task.batched_env((n, m), max_steps=max_steps)
        return play_episodes(policy, env, torch.Generator().manual_seed(seed), max_steps=max_steps)

    capped, free = play(cap), play(None)
    assert not free.cut.any()
    assert capped.cut.sum(1).tolist() == (free.returns > cap).sum(1).tolist()
    for row in range(n):
        assert torch.equal(capped.returns[row].sort().values, free.returns[row].clamp(max=cap).sort().values)
    assert bool((capped.returns[capped.cut] == cap).all())
    same = run_episodes(policy, task.batched_env((n, m), max_steps=cap), torch.Generator().manual_seed(seed))
    assert torch.equal(same, capped.returns)


def test_a_gym_env_cut_by_the_cap_and_not_by_its_own_limit():
    """Acrobot (a gymnasium vector env, its own limit 500): a cap of 40 cuts the episodes still running then; a
    cap above the env's own limit cuts none, since the env ends them first."""
    from distillhub.evaluate.rollout import play_policies
    from distillhub.tasks import parse_task

    task = parse_task("acrobot")

    def zeros(obs):
        return obs.new_zeros(*obs.shape[:2], task.n_actions)

    short = play_policies(zeros, task, 2, 3, generator=torch.Generator().manual_seed(0), max_steps=40)
    assert short.truncated.tolist() == [3, 3] and short.means.tolist() == [-40.0, -40.0]
    past = play_policies(zeros, task, 1, 2, generator=torch.Generator().manual_seed(0), max_steps=600)
    assert past.truncated.tolist() == [0]  # truncated at 500 by Acrobot-v1 itself: not the cap's doing


def test_atari_pipelined_play_counts_the_cut_episodes():
    """The README's Atari example cut short: the pipelined rollout (two emulator parts) counts every episode."""
    pytest.importorskip("ale_py")
    from distillhub.evaluate.core import evaluate

    ds = load_dataset("centipede-k10-l4")
    res = evaluate(ds, "lambda", n_learners=2, n_episodes=2, seed=0, max_steps=25)
    assert res.n_truncated == 4 and "4 of 4 episodes hit --max-steps 25" in res.row()["note"]


def test_a_calibrated_cell_counts_the_episodes_of_the_multiplier_each_learner_kept():
    from distillhub.evaluate.core import CellResult
    from distillhub.fidelity.proxies import _calibrated_cell

    def cell(scores, cut):
        return CellResult("d", "space:mlp", 2, 4, 0, np.array(scores, float), 1.0, "cpu", ["mlp(L=1)", "mlp(L=2)"],
                          "", np.array(cut), 50)

    out = _calibrated_cell([cell([10, 1], [0, 4]), cell([1, 10], [4, 1])], [1.0, 4.0])
    assert out.scores.tolist() == [10, 10] and out.truncated.tolist() == [0, 1] and out.row()["truncated"] == 1
    assert "1 of 8 episodes hit --max-steps 50" in out.row()["note"]


# ------------------------------------------------------------------------ 2: every JSON read through safeload
def _cost_definition(tmp_path: Path) -> Path:
    (tmp_path / "exp.yaml").write_text(json.dumps({"kind": "cost", "title": "t",
                                                   "runs": [{"label": "a run", "run": "runs/a"}]}))
    (tmp_path / "runs" / "a").mkdir(parents=True)
    return tmp_path / "exp.yaml"


def _run_json(**over) -> str:
    summary = {"algorithm": "ppmo", "task": "cartpole-2d", "epochs": 4, "seconds": 2.0, "seconds_per_epoch": 0.5,
               "datapoints": 3, "hardware": "test box", "result": {"mean": 321.0, "std": 1.0, "n_learners": 2}}
    return json.dumps({**summary, **over})


@pytest.mark.parametrize("case", ["deep-list", "deep-object", "fifo", "2 GB", "not an object", "lacks keys",
                                  "mean is text", "broken link"])
def test_a_hostile_run_json_is_one_line(case, tmp_path):
    exp = _cost_definition(tmp_path)
    path = tmp_path / "runs" / "a" / "run.json"
    needle = {
        "deep-list": "nested more than 64 levels deep", "deep-object": "nested more than 64 levels deep",
        "fifo": "is a FIFO (named pipe), not a regular file", "2 GB": "2.1 GB, larger than any run summary",
        "not an object": "expected a JSON object, got list", "lacks keys": "lacks seconds_per_epoch, datapoints",
        "mean is text": "a numeric `mean`", "broken link": "not found",
    }[case]
    if case == "deep-list":
        path.write_text(_deep(20_000))
    elif case == "deep-object":
        path.write_text(_deep(20_000, "{"))
    elif case == "fifo":
        os.mkfifo(path)
    elif case == "2 GB":
        with open(path, "wb") as f:
            f.truncate(2_100_000_000)  # sparse: no disk used
    elif case == "not an object":
        path.write_text("[1, 2]")
    elif case == "lacks keys":
        path.write_text(json.dumps({"algorithm": "ppmo", "task": "t", "epochs": 1, "seconds": 1, "result": {"mean": 1},
                                    "hardware": "h"}))
    elif case == "mean is text":
        path.write_text(_run_json(result={"mean": "high"}))
    elif case == "broken link":
        path.symlink_to(tmp_path / "gone.json")
    rc, _out, err = _cli(["table", str(exp), "--results-dir", str(tmp_path / "results")], seconds=30)
    line = _one_error_line(rc, err, "table")
    assert needle in line, line
    assert not (tmp_path / "results").exists()  # nothing written


def test_a_good_run_json_still_makes_the_cost_table(tmp_path):
    exp = _cost_definition(tmp_path)
    (tmp_path / "runs" / "a" / "run.json").write_text(_run_json())
    rc, out, err = _cli(["table", str(exp), "--results-dir", str(tmp_path / "results")])
    assert rc == 0 and "a run" in out and "test box" in out, err


@FAST
@given(depth=st.integers(1, 30_000), kind=st.sampled_from(["[", "{"]))
def test_any_nesting_of_run_json_and_sessions_json_is_read_or_refused_in_one_line(depth, kind, tmp_path_factory):
    """Property: a run.json or sessions.json nested ``depth`` deep is parsed (within the bound) or refused as one
    distillhub error (run.json) or read as no record (sessions.json); never a RecursionError."""
    from distillhub.distill.runlog import read_sessions
    from distillhub.experiments import load_experiment
    from distillhub.experiments.run import _run_summary

    tmp = tmp_path_factory.mktemp("nest")
    exp = load_experiment(_cost_definition(tmp))
    (tmp / "runs" / "a" / "run.json").write_text(_deep(depth, kind))
    try:
        _run_summary(exp, "runs/a")
    except DistillhubError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 600
        assert ("nested more than" in str(exc)) == (depth > 64)
    (tmp / "sessions.json").write_text(_deep(depth, kind))
    assert read_sessions(tmp) == []  # nested lists or an object: no session records, whatever the depth


@pytest.mark.parametrize("case", ["deep", "fifo", "2 GB", "an object", "absent", "a folder"])
def test_a_damaged_sessions_record_reads_as_none_and_is_started_afresh(case, tmp_path):
    """sessions.json is only informative: any damage reads as no record (at once: a FIFO is not opened for
    reading), and the next start replaces it with a fresh list."""
    from distillhub.distill.runlog import SESSIONS_FILE, read_sessions, record_session

    path = tmp_path / SESSIONS_FILE
    if case == "deep":
        path.write_text(_deep(20_000))
    elif case == "fifo":
        os.mkfifo(path)
    elif case == "2 GB":
        with open(path, "wb") as f:
            f.truncate(2_100_000_000)
    elif case == "an object":
        path.write_text('{"event": "start"}')
    elif case == "a folder":
        path.mkdir()
    assert _within(10, read_sessions, tmp_path) == []
    if case == "a folder":  # read as none, but it cannot be replaced: one line, before the run trains
        with pytest.raises(DistillhubError, match="is a folder, where the run records its sessions in a file"):
            record_session(SimpleNamespace(out=tmp_path, epoch=3), resume=True)
        return
    record_session(SimpleNamespace(out=tmp_path, epoch=3), resume=True)
    sessions = read_sessions(tmp_path)
    assert len(sessions) == 1 and sessions[0]["event"] == "resume" and sessions[0]["epoch"] == 3
    record_session(SimpleNamespace(out=tmp_path, epoch=5), resume=True)
    assert [s["epoch"] for s in read_sessions(tmp_path)] == [3, 5]


@pytest.mark.parametrize("case", ["deep", "fifo", "not an object"])
def test_a_hostile_ground_truth_cache_entry_is_a_miss(case, tmp_path):
    from distillhub.fidelity.groundtruth import _read

    path = tmp_path / "entry.json"
    if case == "deep":
        path.write_text(_deep(20_000, "{"))
    elif case == "fifo":
        os.mkfifo(path)
    else:
        path.write_text("[1]")
    assert _within(10, _read, path, {"k": 1}) is None
    path.unlink()
    path.write_text(json.dumps({"key": {"k": 1}, "score": 3.0}))
    assert _read(path, {"k": 1}) == {"key": {"k": 1}, "score": 3.0}


@pytest.mark.parametrize("case", ["deep", "fifo"])
def test_a_hostile_references_file_is_one_error_naming_the_fix(case, tmp_path):
    from distillhub.references import load_references

    path = tmp_path / "references.json"
    if case == "deep":
        path.write_text(_deep(20_000))
    else:
        os.mkfifo(path)
    exc = _within(10, load_references, path)
    assert isinstance(exc, DistillhubError) and "make_references.py" in str(exc) and "\n" not in str(exc)


def test_the_catalogue_leaves_out_a_fifo_table_and_a_deep_study_with_a_warning(tmp_path):
    from distillhub.site.catalogue import _studies, _tables

    results = tmp_path / "results"
    results.mkdir()
    os.mkfifo(results / "table1.md")
    (results / "table2.md").write_text("# Table 2\n\n| a |\n")
    (results / "fidelity_x.json").write_text(_deep(20_000))
    warnings: list[str] = []
    tables = _within(10, _tables, results, warnings)
    studies = _within(10, _studies, results, set(), warnings)
    assert [t.name for t in tables] == ["table2"] and studies == {}
    assert any("table1.md is a FIFO" in w and "left out" in w for w in warnings), warnings
    assert any("fidelity_x.json is nested more than 64 levels deep" in w for w in warnings), warnings


# ------------------------------------------------------------------------------ 3: the hub's card size-capped
@pytest.fixture
def big_card_repo(hf_env, monkeypatch):
    """A local Hub serving ``org/big``: the bundled tensors and a 2 MB README.md (a card is a few KB)."""
    with HubServer() as hub:
        card = (BUNDLED / "README.md").read_bytes() + b"\n" + b"x" * (2 << 20)
        rev = hub.commit_files("org/big", {"dataset.safetensors": (BUNDLED / "dataset.safetensors").read_bytes(),
                                           "README.md": card})
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
        yield hub, rev


def test_an_oversized_hub_card_is_refused_before_it_is_downloaded(big_card_repo, isolated_cache):
    hub, rev = big_card_repo
    rc, _out, err = _cli(["pull", f"hf://org/big@{rev}", "--no-progress"])
    line = _one_error_line(rc, err, "pull")
    assert f"hf://org/big@{rev}/README.md is 2.1 MB, larger than any dataset card (at most 1.0 MB)" in line, line
    assert ("HEAD", f"/datasets/org/big/resolve/{rev}/README.md") in hub.requests
    assert ("GET", f"/datasets/org/big/resolve/{rev}/README.md") not in hub.requests  # refused from its size
    assert not list(isolated_cache.glob("datasets/hf/*/*"))  # nothing cached


def test_an_oversized_card_already_in_the_hub_cache_is_refused_offline(big_card_repo, monkeypatch):
    """Offline, huggingface_hub's own cache answers; the card there is sized on disk before it is copied."""
    from huggingface_hub import hf_hub_download

    hub, rev = big_card_repo
    for f in ("dataset.safetensors", "README.md"):  # the real client fills its cache, as an earlier tool would
        hf_hub_download("org/big", f, repo_type="dataset", revision=rev, endpoint=hub.endpoint)
    monkeypatch.setenv("DISTILLHUB_OFFLINE", "1")
    rc, _out, err = _cli(["pull", f"hf://org/big@{rev}", "--no-progress"])
    assert "larger than any dataset card" in _one_error_line(rc, err, "pull")


def test_a_card_of_ordinary_size_still_pulls(hf_env, monkeypatch):
    with HubServer() as hub:
        rev = hub.commit_files("org/cp2d", {f: (BUNDLED / f).read_bytes() for f in ("dataset.safetensors", "README.md")})
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
        ds = pull(f"hf://org/cp2d@{rev}", progress=False)
    assert ds.k == 3 and (ds.path / "README.md").read_bytes() == (BUNDLED / "README.md").read_bytes()


def test_an_oversized_hub_picture_is_left_out_and_the_data_still_pulls(hf_env, monkeypatch):
    """The card's preview.png is capped too (limits.MAX_PREVIEW_BYTES): one 17 MB "picture" is refused from its
    size, before a byte of it is fetched, with a warning, and the dataset pulls without it."""
    from distillhub.limits import MAX_PREVIEW_BYTES
    from distillhub.plots.previews import card_text_with_preview

    card = card_text_with_preview((BUNDLED / "README.md").read_text(encoding="utf-8")).encode()
    with HubServer() as hub:
        rev = hub.commit_files("org/pic", {"dataset.safetensors": (BUNDLED / "dataset.safetensors").read_bytes(),
                                           "README.md": card, "preview.png": b"\x89PNG" + b"0" * (17 << 20)})
        monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
        with pytest.warns(UserWarning, match=r"preview.png is 17.8 MB, larger than any card's picture .*pulled without the picture"):
            ds = pull(f"hf://org/pic@{rev}", progress=False)
        assert ("GET", f"/datasets/org/pic/resolve/{rev}/preview.png") not in hub.requests
    assert MAX_PREVIEW_BYTES == 16 << 20
    assert ds.k == 3 and not (ds.path / "preview.png").exists()


# -------------------------------------------------------------------------- 4: a 100,000-wide dataset's picture
def _wide(k: int = 3, dims: int = 25_000) -> Dataset:
    from distillhub.tasks import parse_task

    task = parse_task(f"cartpole-{dims}d")
    g = torch.Generator().manual_seed(0)
    return Dataset.from_tensors(torch.randn(k, task.obs_dim, generator=g), torch.randn(k, task.n_actions, generator=g),
                                0.1, task, name="wide", provenance={"kind": "test"})


def test_the_picture_of_a_100000_wide_dataset_is_bounded(tmp_path):
    from distillhub.plots import figure_pixels, save_figure

    ds = _wide()
    assert tuple(ds.x.shape) == (3, 100_000)
    start = time.perf_counter()
    fig = ds.plot()
    path = save_figure(fig, tmp_path / "wide.png")
    seconds = time.perf_counter() - start
    assert seconds < 30, seconds  # 16 axes drawn: about 2 s (all 25,000 took matplotlib many minutes)
    assert path.is_file() and path.stat().st_size > 1000 and figure_pixels(fig)[0] >= 800
    assert "axes 1-16 of 25000 shown" in fig.get_suptitle()
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(t.startswith("most probable of all 50000: axis ") for t in texts)
    bars = sum(len(ax.patches) for ax in fig.axes)
    assert bars == 3 * (16 * 4 + 16 * 2)


def test_show_plot_of_a_wide_dataset_folder_finishes(tmp_path, capsys):
    _wide().save(tmp_path / "wide")
    rc, out, err = _cli(["show", str(tmp_path / "wide"), "--plot", "-o", str(tmp_path / "w.png")], seconds=60)
    assert rc == 0 and (tmp_path / "w.png").is_file() and "wrote" in out, err


def test_a_narrow_cart_pole_keeps_its_picture():
    """Up to 16 axes nothing is left out and the title says nothing of axes."""
    fig = load_dataset("cartpole-5d-k6").plot()
    assert "axes" not in fig.get_suptitle()
    assert sum(len(ax.patches) for ax in fig.axes) == 6 * (5 * 4 + 5 * 2)
    assert "most probable" not in " ".join(t.get_text() for ax in fig.axes for t in ax.texts)


def test_a_heatmap_names_at_most_forty_features():
    """Humanoid's 376 observation entries: every ninth is named, not all 376."""
    from distillhub.plots.datasets import MAX_TICKS
    from distillhub.tasks import parse_task

    task = parse_task("humanoid-v4")
    g = torch.Generator().manual_seed(0)
    ds = Dataset.from_tensors(torch.randn(4, task.obs_dim, generator=g), torch.randn(4, task.n_actions, generator=g),
                              0.1, task, name="humanoid-test", provenance={"kind": "test"})
    fig = ds.plot()
    assert task.obs_dim == 376 and len(fig.axes[0].get_xticks()) <= MAX_TICKS + 2


# ------------------------------------------------------------- 5: what trying the examples still found
@pytest.mark.parametrize("kind", ["missing", "a file"])
def test_pull_refuses_a_named_mirror_that_is_no_folder_even_where_it_goes_unused(kind, tmp_path):
    """`eval --mirror X` refused a missing X; `pull NAME --mirror X` of a bundled (or cached) NAME accepted it
    silently. Both refuse it now, and the message says what is there."""
    mirror = tmp_path / "mirror"
    if kind == "a file":
        mirror.write_text("x")
    rc, _out, err = _cli(["pull", "cartpole-2d-k3", "--mirror", str(mirror), "--no-progress"])
    line = _one_error_line(rc, err, "pull")
    assert f"mirror folder {mirror} " + ("does not exist" if kind == "missing" else "is a file, not a folder") in line
    with pytest.raises(DistillhubError, match="mirror folder"):
        pull("cartpole-2d-k3", mirror=mirror, progress=False)
    (tmp_path / "real").mkdir()
    assert pull("cartpole-2d-k3", mirror=tmp_path / "real", progress=False).k == 3  # a real one, unused: fine


def test_show_of_a_folder_says_what_show_takes(tmp_path):
    rc, _out, err = _cli(["show", str(BUNDLED)])
    line = _one_error_line(rc, err, "show")
    assert "is no dataset name but a dataset folder" in line and "--plot" in line, line
    rc, _out, err = _cli(["show", "no/such/name"])
    assert "has 2 `/`" in _one_error_line(rc, err, "show")  # not a path: the name parser's own message


WRONG = [3, 2.5, None, True, "text", b"bytes", [1], {"a": 1}, ("t",), object()]


@FAST
@given(argument=st.sampled_from(["x", "y", "task", "name", "provenance", "distribution", "learner_spec", "version",
                                 "license", "description", "tags", "extras"]),
       value=st.sampled_from(WRONG))
def test_from_tensors_refuses_every_wrong_type_with_its_own_error(argument, value):
    """Property (class 8): any argument of ``Dataset.from_tensors`` replaced by a value of a random type is
    accepted where that type is right, else refused with a distillhub error (a ``TypeError`` too) naming it;
    never an AttributeError or a card that cannot be saved and loaded back."""
    from distillhub.errors import DistillhubTypeError

    ds = load_dataset("cartpole-2d-k3")
    kwargs: dict[str, Any] = {"x": ds.x, "y": ds.y, "task": ds.task, "name": "typed", "provenance": {"kind": "test"}}
    kwargs[argument] = value
    try:
        made = Dataset.from_tensors(kwargs.pop("x"), kwargs.pop("y"), 0.5, kwargs.pop("task"), **kwargs)
    except DistillhubError as exc:
        assert "\n" not in str(exc)
        if isinstance(exc, DistillhubTypeError):
            assert exc.argument == argument and isinstance(exc, TypeError)
        return
    from distillhub.card import validate_card

    validate_card(made.card.meta)  # what was accepted is a card that loads


def test_from_tensors_refuses_a_card_its_loader_would_refuse(tmp_path):
    ds = load_dataset("cartpole-2d-k3")
    for kwargs, needle in [({"name": "", "provenance": {"kind": "t"}}, "field `name`"),
                           ({"name": "n", "provenance": {}}, "provenance.kind"),
                           ({"name": "n", "provenance": {"kind": 3}}, "provenance.kind")]:
        with pytest.raises(DistillhubError, match=needle):
            Dataset.from_tensors(ds.x, ds.y, 0.5, ds.task, **kwargs)
    made = Dataset.from_tensors(ds.x, ds.y, 0.5, ds.task, name="ctl\x1b[31m\n", provenance={"kind": "t"})
    assert made.name == "ctl[31m"  # control characters stripped before the name is stored
    assert Dataset.load(made.save(tmp_path / "d")).name == "ctl[31m"


def test_dataset_train_takes_a_learner_batch_only():
    from distillhub.errors import InvalidArgumentTypeError

    ds = load_dataset("cartpole-2d-k3")
    for wrong in (3, torch.nn.Linear(8, 4), [1, 2]):
        with pytest.raises(InvalidArgumentTypeError, match=r"Dataset\.train takes a batch of learners \(LearnerBatch.*train_module"):
            ds.train(wrong)


def test_verify_refuses_what_is_not_a_list_of_names():
    from distillhub.errors import InvalidNameError
    from distillhub.registry.ops import verify

    for wrong in (3, "cartpole-2d-k3", {"a": 1}):
        with pytest.raises(InvalidNameError, match="verify takes a list of dataset names"):
            verify(wrong)


def test_an_unknown_card_distribution_lists_each_known_one_once(tmp_path):
    shutil.copytree(BUNDLED, tmp_path / "d")
    card = tmp_path / "d" / "README.md"
    card.write_text(card.read_text().replace("distribution: lambda", "distribution: nope", 1))
    rc, _out, err = _cli(["eval", str(tmp_path / "d"), "--agents", "1", "--episodes", "1", "--no-progress"])
    line = _one_error_line(rc, err, "eval")
    known = line.split("use one of ", 1)[1].split(", space:NAME")[0].split(", ")
    assert "nope" in line and len(known) == len(set(known)) and "lambda" in known, line
