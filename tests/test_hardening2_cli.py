"""Issue 37, classes 5, 9 and 10 and the newcomer's pass: outputs never destroy inputs, ``--dist`` specs split
where they should and say what is wrong, error lines are bounded, ignored flags are refused, one output flag
convention, argparse errors name the sub-command, a budgeted run's bar follows its budget.

Property-based where a class is open-ended (hypothesis): random output paths among a run's inputs and the
files around them (never is an input's byte changed, never an ``OSError`` after the work), random ``--dist``
strings built from spec parts (each parsed or refused in one line), random message sizes and characters (one
bounded line). The CLI runs in-process through ``distillhub.cli.main``; the evaluation itself is stubbed where
only the checks before it are under test.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from distillhub.cli import COMMANDS, build_parser, main
from distillhub.errors import MAX_MESSAGE_CHARS, DistillhubError, InvalidSpecError, one_line, strip_control

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "distillhub" / "data" / "cartpole-2d-k3"
SLOW_OK = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return rc, out, err


def _refused(rc: int, err: str, command: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith(f"distillhub {command}"), err


@pytest.fixture
def stub_eval(monkeypatch):
    """``eval``'s cells replaced by one fake row each: what runs before them (the checks) is real."""
    from distillhub.evaluate import tables

    def fake(datasets, dists, opts, **kw):
        return pd.DataFrame([{"dataset": ds.name, "distribution": getattr(d, "name", d), "n_learners": 1,
                              "n_episodes": 1, "mean": 1.0, "std": 0.0, "iqm": 1.0, "ci_low": 1.0, "ci_high": 1.0,
                              "seconds": 0.0, "note": ""} for ds in datasets for d in dists])

    monkeypatch.setattr(tables, "evaluate_table", fake)


# ------------------------------------------------------------------ class 5: outputs never destroy inputs
def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A tree of inputs: a dataset folder, an authors'-style .pt beside it, a run folder, a FIFO, a plain file."""
    import torch

    d = tmp_path_factory.mktemp("inputs")
    shutil.copytree(BUNDLED, d / "ds")
    torch.save({"x": torch.randn(3, 8), "y": torch.randn(3, 4), "inner_lr": torch.tensor(0.5)}, d / "legacy.pt")
    (d / "run").mkdir()
    (d / "run" / "curves.csv").write_text("meta_epoch,seconds,train_return\n1,0.1,10\n2,0.2,12\n")
    (d / "notes.txt").write_text("keep me\n")
    os.mkfifo(d / "fifo")
    return d


CANDIDATES = ["ds", "ds/dataset.safetensors", "ds/README.md", "ds/new.md", "legacy.pt", "notes.txt", "fifo",
              "run", "run/curves.csv", "run/new.txt", "new/deeper/out.md", "notes.txt/below.md", "", "/dev/null",
              "/dev/full", "/dev/zero", "."]


@SLOW_OK
@given(choice=st.sampled_from(CANDIDATES), dataset=st.sampled_from(["ds", "legacy.pt", "cartpole-2d-k3"]))
def test_eval_output_never_overwrites_an_input(choice, dataset, inputs, stub_eval, capsys):
    """Whatever --output names among the inputs and the files around them: the dataset files (a folder's
    tensors and card, an authors' .pt) are never changed, and a refusal is one line before any work."""
    datasets = {k: v for k, v in _digest(inputs).items() if k.startswith("ds/") or k == "legacy.pt"}
    plain = {p: (inputs / p).read_text() for p in ("notes.txt", "run/curves.csv")}
    out = choice if choice.startswith("/") else str(inputs / choice) if choice else ""
    src = str(inputs / dataset) if dataset != "cartpole-2d-k3" else dataset
    rc, _, err = _cli(["eval", src, "--agents", "1", "--episodes", "1", "--no-progress", "--output", out], capsys)
    after = _digest(inputs)
    assert {k: after.get(k) for k in datasets} == datasets, f"--output {out} changed a dataset file"
    if rc != 0:
        _refused(rc, err, "eval")
        assert all((inputs / p).read_text() == text for p, text in plain.items())
        return
    target = Path(out) if out else None
    if target is not None:
        assert target.is_file()
        rel = target.relative_to(inputs) if target.is_relative_to(inputs) else None
        if rel is not None and str(rel) in plain:  # a plain file that is no input may be replaced, as `>` would
            target.write_text(plain[str(rel)])
        elif rel is not None:  # a new file: put the tree back as it was
            target.unlink()
            for parent in target.parents:
                if parent == inputs or any(parent.iterdir()):
                    break
                parent.rmdir()


@pytest.mark.parametrize("output, needle", [
    ("/dev/null", "character device"), ("{d}/fifo", "FIFO"), ("{d}/ds/dataset.safetensors", "dataset file"),
    ("{d}/ds/README.md", "dataset file"), ("{d}/legacy.pt", "dataset file"), ("{d}/ds", "is a folder"),
])
def test_eval_output_refused_before_any_work(output, needle, inputs, monkeypatch, capsys):
    from distillhub import registry

    monkeypatch.setattr(registry, "load_dataset", lambda *a, **k: pytest.fail("loaded before the output was checked"))
    rc, _, err = _cli(["eval", str(inputs / "ds"), "--no-progress", "--output", output.format(d=inputs)], capsys)
    _refused(rc, err, "eval")
    assert needle in err


class _Started(Exception):
    pass


@pytest.fixture
def stub_training(monkeypatch):
    from distillhub.distill import ppmo

    def started(settings, out, **kw):
        raise _Started(str(out))

    monkeypatch.setattr(ppmo, "PPMORun", started)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(out=st.sampled_from(["run", "ds", "fifo", "notes.txt", "/dev/null", "new-run", "run/deeper", "ds/dataset"]),
       init=st.sampled_from(["", "run", "ds"]))
def test_distill_out_never_overwrites_an_input(out, init, inputs, stub_training, capsys):
    """A run folder is refused when a file the run writes there (its checkpoint, curves, dataset) would be an
    --init-from input, hold one, or overwrite one of its files; anything accepted writes only new paths."""
    from distillhub.commands.training import RUN_FILES

    (inputs / "run" / "dataset").mkdir(exist_ok=True)
    shutil.copy(BUNDLED / "dataset.safetensors", inputs / "run" / "dataset" / "dataset.safetensors")
    before = _digest(inputs)
    target = out if out.startswith("/") else str(inputs / out)
    argv = ["distill", "cartpole", "--dims", "2", "--k", "3", "-o", target, "--no-progress"]
    if init:
        argv += ["--init-from", str(inputs / init)]
    try:
        rc, _, err = _cli(argv, capsys)
    except _Started:
        if init:
            source = (inputs / init).resolve()
            for name in RUN_FILES:
                p = (Path(target) / name).resolve()
                assert not (p == source or source.is_relative_to(p) or (p.exists() and p.is_relative_to(source))), p
        return
    finally:
        assert _digest(inputs) == before
    _refused(rc, err, "distill")


def test_distill_out_that_is_a_device_or_file_gets_one_line_before_the_work(inputs, stub_training, capsys):
    for out, needle in (("/dev/null", "character device"), (str(inputs / "notes.txt"), "is a file"),
                        (str(inputs / "fifo"), "FIFO")):
        rc, _, err = _cli(["distill", "cartpole", "--out", out, "--no-progress"], capsys)
        _refused(rc, err, "distill")
        assert needle in err and "not a folder" in err


def test_init_from_run_folder_as_out_refused(inputs, stub_training, capsys):
    (inputs / "run" / "dataset").mkdir(exist_ok=True)
    shutil.copy(BUNDLED / "dataset.safetensors", inputs / "run" / "dataset" / "dataset.safetensors")
    run = str(inputs / "run")
    rc, _, err = _cli(["distill", "cartpole", "--init-from", run, "--out", run, "--no-progress"], capsys)
    _refused(rc, err, "distill")
    assert "would overwrite the input" in err


def test_table_output_never_replaces_its_definition(tmp_path, capsys):
    definition = tmp_path / "t.yaml"
    definition.write_text("name: t\n")
    rc, _, err = _cli(["table", str(definition), "--output", str(definition)], capsys)
    _refused(rc, err, "table")
    assert definition.read_text() == "name: t\n" and "would overwrite the input" in err


def test_curves_output_checked_before_reading_runs(inputs, capsys):
    rc, _, err = _cli(["curves", str(inputs / "run"), "-o", "/dev/null"], capsys)
    _refused(rc, err, "curves")
    rc, _, err = _cli(["curves", str(inputs / "run"), "-o", str(inputs / "run" / "curves.csv")], capsys)
    _refused(rc, err, "curves")
    assert (inputs / "run" / "curves.csv").read_text().startswith("meta_epoch")


def test_curves_title_control_characters_stripped(inputs, tmp_path, capsys, monkeypatch):
    from distillhub import plots

    seen = {}

    def figure(runs, title=None):
        seen["title"] = title
        from distillhub.plots.base import new_figure

        return new_figure(2, 1)

    monkeypatch.setattr(plots, "curves_figure", figure)
    rc, out, _ = _cli(["curves", str(inputs / "run"), "-o", str(tmp_path / "c.png"), "--title", "a\x1b[31mb\nc"], capsys)
    assert rc == 0 and seen["title"] == "a[31mbc" and "\x1b" not in out


# ------------------------------------------------------------------ class 9: --dist specs
FIELD = st.one_of(
    st.tuples(st.sampled_from(["L", "h"]), st.one_of(st.integers(-2, 300).map(str), st.sampled_from(["x", "1e3", ""]))),
    st.tuples(st.sampled_from(["act", "init"]), st.sampled_from(["tanh", "relu", "linear", "xavier", "orthogonal",
                                                                 "Relu", "", "kaiming"])),
    st.tuples(st.sampled_from(["gain", "out_gain"]), st.sampled_from(["1", "0.01", "nan", "-1", "x", "inf"])),
    st.tuples(st.sampled_from(["foo", "inti", "", "L L"]), st.sampled_from(["1", "x"])),
)
SPEC = st.builds(lambda fam, fields, close: f"{fam}({','.join(f'{k}={v}' for k, v in fields)}{')' if close else ''}",
                 st.sampled_from(["mlp", "nature_cnn", "MLP", "", "cnn"]), st.lists(FIELD, max_size=4),
                 st.booleans())
DIST = st.one_of(SPEC, st.sampled_from(["lambda", "xe", "random-h", "lamda", "", " ", "space:mlp", "random-L"]),
                 st.text(alphabet="(),=mlpLh0123 ", max_size=16))


@settings(max_examples=150, deadline=None)
@given(parts=st.lists(DIST, min_size=1, max_size=3))
def test_dist_strings_parsed_or_refused_naming_the_problem(parts):
    from distillhub.learners.distributions import get_distribution, split_distributions

    text = ",".join(parts)
    try:
        dists = [get_distribution(n) for n in split_distributions(text)]
    except DistillhubError as exc:
        assert isinstance(exc, ValueError) and "\n" not in str(exc)
        # never the old report of a spec cut at its first comma (`mlp(L=2` for `mlp(L=2,h=64)`)
        for p in parts:
            head = p.split(",")[0]
            if p.count("(") == p.count(")") == 1 and p.endswith(")") and "," in p and head not in parts:
                assert f"malformed learner spec `{head}`" not in str(exc), str(exc)
        return
    assert all(d.sample(1, __import__("torch").Generator().manual_seed(0)) for d in dists)


def test_readme_dist_example_is_one_distribution():
    from distillhub.learners.distributions import get_distribution, split_distributions

    names = split_distributions("mlp(L=3,h=128,act=relu,init=xavier)")
    assert names == ["mlp(L=3,h=128,act=relu,init=xavier)"]
    assert get_distribution(names[0]).name == "mlp(L=3,h=128,act=relu,init=xavier)"
    assert split_distributions("lambda, mlp(L=1,h=8) ,xe,,") == ["lambda", "mlp(L=1,h=8)", "xe"]


@pytest.mark.parametrize("text, needle", [
    ("mlp(L=2", "never closed"), ("mlp(L=2,h=64,foo=1)", "unknown field `foo`"), ("mlp(L=2,h=x)", "h must be an integer"),
    ("mlp(L=2,act=Relu)", "unknown activation `Relu`"), ("mlp(L=2,L=3)", "given twice"), ("mlp(h=0)", "width h"),
    ("lambda)", "closes no"),
])
def test_dist_errors_say_what_is_wrong(text, needle, capsys):
    rc, _, err = _cli(["eval", "cartpole-2d-k3", "--dist", text, "--no-progress"], capsys)
    _refused(rc, err, "eval")
    assert needle in err


def test_readme_dist_example_runs_through_the_cli(stub_eval, capsys):
    rc, out, err = _cli(["eval", "cartpole-2d-k3", "--dist", "mlp(L=3,h=128,act=relu,init=xavier),lambda",
                         "--no-progress", "--format", "csv"], capsys)
    assert rc == 0, err
    assert "mlp(L=3,h=128,act=relu,init=xavier)" in out and "lambda" in out


# ------------------------------------------------------------------ class 9: bounded, clean lines
@settings(max_examples=60, deadline=None)
@given(text=st.text(max_size=50).map(lambda t: t * 7000), tail=st.text(max_size=20))
def test_every_error_line_is_bounded_and_one_line(text, tail):
    exc = DistillhubError(text + tail)
    shown = str(exc)
    assert "\n" not in shown and "\r" not in shown and "\x1b" not in shown
    assert len(shown) <= MAX_MESSAGE_CHARS + 60


def test_a_20000_key_message_is_cut_keeping_its_end(capsys, monkeypatch):
    keys = ", ".join(f"key{i}" for i in range(20_000))

    def boom(args):
        raise InvalidSpecError(f"unknown fields {keys}; fix: drop them")

    monkeypatch.setitem(COMMANDS, "eval", COMMANDS["eval"].__class__(**{**COMMANDS["eval"].__dict__, "run": boom}))
    rc, _, err = _cli(["eval", "x"], capsys)
    assert rc == 2 and err.count("\n") == 1 and len(err) < MAX_MESSAGE_CHARS + 200
    assert err.rstrip().endswith("fix: drop them") and "characters left out" in err


def test_invisible_characters_are_named():
    assert one_line("\ufefflambda") == "<BOM U+FEFF>lambda"
    assert one_line("a\u200bb\u202ec") == "a<U+200B>b<U+202E>c"
    assert strip_control("na\x1b[1mme\u200b\n") == "na[1mme"


@pytest.mark.parametrize("argv", [["eval", "cartpole-2d-k3", "--dist", "\ufefflambda"]])
def test_a_bom_in_a_name_is_shown(argv, capsys):
    rc, _, err = _cli(argv, capsys)
    _refused(rc, err, "eval")
    assert "<BOM U+FEFF>lambda" in err


def _all_parsers():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        p.format_help()  # builds it
        yield name, p
        for a in p._actions:
            if a.__class__.__name__ == "_SubParsersAction":
                for fam, fp in a.choices.items():
                    yield f"{name} {fam}", fp


def test_no_help_prints_a_doubled_percent():
    for name, p in _all_parsers():
        text = p.format_help()
        assert "%%" not in text, name


# ------------------------------------------------------------------ class 10: flags that would be ignored
@pytest.mark.parametrize("argv, needle", [
    (["eval", "cartpole-2d-k3", "--act", "relu"], "--act applies to --arch-grid"),
    (["eval", "cartpole-2d-k3", "--paper-rows"], "--paper-rows applies to --arch-grid"),
    (["eval", "cartpole-2d-k3", "--warmup-steps", "50"], "--warmup-steps"),
    (["eval", "cartpole-2d-k3", "--mirror", "/nonexistent-mirror"], "does not exist"),
    (["show", "cartpole-2d-k3", "--json", "--plot"], "--json"),
])
def test_ignored_flags_are_refused(argv, needle, capsys):
    rc, _, err = _cli([*argv, *(["--no-progress"] if argv[0] == "eval" else [])], capsys)
    _refused(rc, err, argv[0])
    assert needle in err


def test_act_still_works_with_an_arch_grid(capsys):
    rc, out, err = _cli(["eval", "cartpole-2d-k3", "--arch-grid", "h=8", "--act", "relu", "--agents", "1",
                         "--episodes", "1", "--no-progress", "--format", "csv"], capsys)
    assert rc == 0, err
    assert "act=relu" in out


# ------------------------------------------------------------------ newcomer's pass
def test_one_output_flag_convention_with_the_old_spellings():
    parser = build_parser()
    cases = {"eval": ["cartpole-2d-k3"], "table": ["t.yaml"], "curves": ["run"], "show": ["x"], "import": ["x.pt"],
             "fidelity": ["x"], "site": []}
    for command, pos in cases.items():
        for flag in ("-o", "--output"):
            ns = parser.parse_args([command, *pos, flag, "OUT"])
            assert "OUT" in (getattr(ns, "output", None), getattr(ns, "out", None)), (command, flag)
    for argv in (["eval", "x", "-O", "OUT"], ["table", "x", "-O", "OUT"], ["import", "x", "--out", "OUT"],
                 ["fidelity", "x", "--out", "OUT"], ["distill", "cartpole", "--out", "OUT"],
                 ["rl", "cartpole", "--out", "OUT"], ["distill", "cartpole", "-o", "OUT"],
                 ["rl", "cartpole", "--output", "OUT"]):
        ns = parser.parse_args(argv)
        assert "OUT" in (getattr(ns, "output", None), getattr(ns, "out", None)), argv


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=st.sampled_from([["eval", "x"], ["distill", "cartpole"], ["rl", "mujoco"], ["show", "x"], ["list"],
                                ["fidelity", "x"], ["curves", "r"]]),
       extra=st.sampled_from(["--bogus", "--agentz=3", "stray", "--memory"]))
def test_argparse_errors_name_the_subcommand(command, extra, capsys):
    rc, _, err = _cli([*command, extra], capsys)
    assert rc == 2 and err.count("\n") == 1, err
    prog = "distillhub " + " ".join(command[:2] if command[0] in ("distill", "rl") else command[:1])
    assert err.startswith(f"{prog}: error:"), err


class _FakeRun:
    def __init__(self, budget: float, total: int):
        from types import SimpleNamespace

        self.s = SimpleNamespace(time_budget_s=budget, eval_every=0, checkpoint_every_s=1e9, checkpoint_every=0,
                                 final_learners=7, final_episodes=3)
        self.epoch, self.elapsed, self.history, self.total = 0, 0.0, [], total
        self.checkpoints = 0
        self.checkpoint_path = Path("unused")

    def checkpoint(self):
        self.checkpoints += 1


def test_budgeted_run_bar_follows_the_budget_and_the_final_evaluation_is_announced(capsys):
    import time

    from distillhub.distill.runlog import drive

    run = _FakeRun(1.0, 20_000)
    drive(run, total=20_000, desc="PPMO test", counter="meta_epoch", step=lambda: (time.sleep(0.01), {})[1],
          evaluate=lambda: 0.0, postfix=lambda row: {}, progress=True)
    err = capsys.readouterr().err.replace("\r", "\n")
    assert 0 < run.epoch < 20_000 and run.elapsed >= 1.0
    assert "/20000" not in err.split("ep=")[0], err[-500:]  # the bar counts the budget's seconds, not 20000 epochs
    assert "ep=" in err and " s [" in err
    assert "final evaluation: 7 learners x 3 episodes" in err and "--time-budget-s 1 spent" in err


def test_unbudgeted_run_counts_epochs():
    from distillhub.distill.runlog import drive

    run = _FakeRun(0.0, 3)
    drive(run, total=3, desc="t", counter="epoch", step=dict, evaluate=lambda: 0.0, postfix=lambda r: {},
          progress=False)
    assert run.epoch == 3 and run.checkpoints == 1


def test_arch_grid_row_l0_is_evaluated_once(monkeypatch):
    import distillhub as dh
    from distillhub.evaluate import tables

    planned = []
    real = tables.plan_cell
    monkeypatch.setattr(tables, "plan_cell", lambda ds, dist, **kw: (planned.append(dist.name), real(ds, dist, **kw))[1])
    df = dh.evaluate_grid("cartpole-2d-k3", "L=0,h=8..32", n_learners=1, n_episodes=1)
    assert len(planned) == 1 and len(df) == 3 and df["mean"].nunique() == 1
    assert all("evaluated once" in n for n in df["note"])


def test_ale_banner_stays_off_stderr():
    pytest.importorskip("ale_py")
    code = "from distillhub.envs.atari import make_reference_env\ne = make_reference_env('Pong')\ne.reset(seed=0)\ne.close()"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "A.L.E" not in proc.stderr and "Powered by Stella" not in proc.stderr, proc.stderr
