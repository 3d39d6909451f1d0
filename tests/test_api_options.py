"""EvalOptions: every evaluation setting reaches the evaluator, whether it comes from the API
(``dh.evaluate``, ``dh.evaluate_grid``), from ``evaluate_table`` or from ``distillhub eval``'s flags.

Each path is run with every setting away from its default, and the rows it returns are checked
against the evaluator's own row for the same options and for what each setting does (counts, seed
and device in the row, the warm-up's length in the note, episodes cut at ``max_steps``, the random
agent's row, chunks of ``max_envs`` episodes changing the random draws, a foreign ``env`` refused).
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math

import pytest

import distillhub as dh
from distillhub.cli import main
from distillhub.commands.evaluate import EVAL_FLAGS
from distillhub.errors import DistillhubError
from distillhub.evaluate import core
from distillhub.evaluate.options import EvalOptions
from distillhub.evaluate.tables import evaluate_table
from distillhub.registry import load_dataset

try:
    from conftest import NEEDS_MIRROR, authors_mirror
except ImportError:  # run from the project root as a package
    from tests.conftest import NEEDS_MIRROR, authors_mirror

IDP = "inverteddoublependulum-k64"  # bundled MuJoCo dataset: obs_norm, warmup_steps and env mean something
# every setting but the Atari ones away from its default (max_envs only chunks discrete-action cells: see CHUNKS)
MUJOCO = EvalOptions(n_learners=3, n_episodes=2, seed=5, device="cpu:0", max_envs=19_999, max_steps=7,
                     obs_norm="warmup", warmup_steps=50, env="InvertedDoublePendulum-v4", protocol="v1",
                     random_agent=True)
# 3 episodes at a time: one learner per chunk, so the episodes draw other random numbers than all four at once
CHUNKS = EvalOptions(n_learners=4, n_episodes=3, seed=1, max_envs=3)
IDP_MAX_REWARD_PER_STEP = 10.0  # alive bonus 10 minus penalties


def _settings(opts: EvalOptions) -> dict:
    """The fields of ``opts`` that differ from the defaults, as keyword arguments."""
    default = EvalOptions()
    return {f.name: getattr(opts, f.name) for f in dataclasses.fields(opts) if getattr(opts, f.name) != getattr(default, f.name)}


def _argv(opts: EvalOptions) -> list[str]:
    """``distillhub eval`` flags for ``opts``, through the CLI's own field -> flag table."""
    argv = []
    for name, value in _settings(opts).items():
        flag = "--" + EVAL_FLAGS[name].replace("_", "-")
        argv += [flag] if value is True else [flag, str(value)]
    return argv


def via_api(name, dist, opts, capsys):
    return dh.evaluate(name, dist, **_settings(opts)).to_dict("records")


def via_api_options(name, dist, opts, capsys):
    return dh.evaluate(name, [dist], options=opts).to_dict("records")


def via_table(name, dist, opts, capsys):
    return evaluate_table([load_dataset(name)], [dist], opts).to_dict("records")


def via_cli(name, dist, opts, capsys):
    capsys.readouterr()
    rc = main(["eval", name, "--dist", dist, *_argv(opts), "--format", "json", "--no-progress"])
    out, err = capsys.readouterr()
    if rc != 0:
        raise DistillhubError(err.strip())
    return json.loads(out)


ENTRY_POINTS = {"api": via_api, "api-options": via_api_options, "evaluate_table": via_table, "cli": via_cli}


def _same_row(got: dict, want: dict) -> None:
    for key, value in want.items():
        if key == "seconds":
            continue
        if isinstance(value, float):  # the CLI's JSON keeps 10 significant digits
            assert math.isclose(got[key], value, rel_tol=1e-9) or (math.isnan(got[key]) and math.isnan(value)), key
        else:
            assert got[key] == value, key


def test_options_are_the_evaluators_keywords():
    """``cell_kwargs`` is exactly what ``core.evaluate`` takes besides the dataset, distribution and progress
    callback, ``random_kwargs`` what ``core.evaluate_random`` takes; the CLI has a flag for every field."""
    params = inspect.signature(core.evaluate).parameters
    assert set(EvalOptions().cell_kwargs()) == set(params) - {"dataset", "distribution", "on_step", "executor"}
    for name, value in EvalOptions().cell_kwargs().items():
        assert params[name].default == value, f"EvalOptions.{name}'s default differs from core.evaluate's"
    assert set(EvalOptions().random_kwargs()) <= set(inspect.signature(core.evaluate_random).parameters)
    assert set(EVAL_FLAGS) == {f.name for f in dataclasses.fields(EvalOptions)}
    atari = {"precision", "pipeline"}  # test_atari_options_reach_the_evaluator moves those
    assert set(_settings(MUJOCO)) | atari == set(EVAL_FLAGS), "MUJOCO must move every other setting"


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_every_option_reaches_the_evaluator(entry, capsys):
    run = ENTRY_POINTS[entry]
    cell, random_row = run(IDP, "lambda", MUJOCO, capsys)
    _same_row(cell, core.evaluate(load_dataset(IDP), "lambda", **MUJOCO.cell_kwargs()).row())
    assert (cell["n_learners"], cell["n_episodes"], cell["seed"], cell["device"]) == (3, 2, 5, "cpu:0")
    assert "estimated by a 50-step warm-up" in cell["note"]
    assert cell["mean"] <= MUJOCO.max_steps * IDP_MAX_REWARD_PER_STEP  # the dataset's learners score thousands uncut
    assert random_row["distribution"] == "random-agent" and random_row["dataset"] == IDP
    assert (random_row["n_learners"], random_row["n_episodes"], random_row["seed"], random_row["device"]) == (3, 2, 5, "cpu:0")
    assert random_row["mean"] <= MUJOCO.max_steps * IDP_MAX_REWARD_PER_STEP

    (chunked,) = run("cartpole-2d-k3", "xe-1", CHUNKS, capsys)
    cp = load_dataset("cartpole-2d-k3")
    want = core.evaluate(cp, "xe-1", **CHUNKS.cell_kwargs()).row()
    _same_row(chunked, want)
    assert want["mean"] != core.evaluate(cp, "xe-1", **CHUNKS.replace(max_envs=20_000).cell_kwargs()).row()["mean"]

    with pytest.raises(DistillhubError, match="another version of that environment"):
        run(IDP, "lambda", MUJOCO.replace(env="InvertedDoublePendulum-v5"), capsys)


def test_grid_takes_every_option():
    df = dh.evaluate_grid(IDP, "L=1,h=16", **_settings(MUJOCO))
    cell, random_row = df.to_dict("records")
    assert (cell["L"], cell["h"], cell["n_learners"], cell["n_episodes"], cell["seed"], cell["device"]) == (1, 16, 3, 2, 5, "cpu:0")
    assert "estimated by a 50-step warm-up" in cell["note"]
    assert cell["mean"] <= MUJOCO.max_steps * IDP_MAX_REWARD_PER_STEP
    assert random_row["distribution"] == "random-agent" and df["L"].isna().tolist() == [False, True]
    with pytest.raises(DistillhubError, match="another version of that environment"):
        dh.evaluate_grid(IDP, "L=1,h=16", options=MUJOCO.replace(env="InvertedDoublePendulum-v5"))


def test_cli_arch_grid_takes_every_option(capsys):
    rc = main(["eval", IDP, "--arch-grid", "L=1,h=16", *_argv(MUJOCO), "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "h=16" in out and "L=1" in out and "random-agent" in out and "50-step warm-up" in out


def test_unknown_setting_says_which(capsys):
    with pytest.raises(TypeError, match="did you mean `n_learners`"):
        dh.evaluate("cartpole-2d-k3", n_learner=2)
    with pytest.raises(TypeError, match="options must be an EvalOptions"):
        evaluate_table([load_dataset("cartpole-2d-k3")], ["lambda"], {"n_learners": 2})


@pytest.fixture
def mirror():
    m = authors_mirror()
    if m is None:
        pytest.skip(NEEDS_MIRROR)
    return m


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_atari_options_reach_the_evaluator(entry, capsys, mirror, monkeypatch):
    """``precision`` and ``pipeline`` mean something only on Atari: their notes say they were used."""
    monkeypatch.setenv("DISTILLHUB_MIRROR", str(mirror))
    opts = EvalOptions(n_learners=2, n_episodes=1, max_steps=20, precision="bfloat16", pipeline="ale-vector")
    (cell,) = ENTRY_POINTS[entry]("rl2sl/centipede-k10", "lambda", opts, capsys)
    assert "learners play in bfloat16" in cell["note"] and "played on the ale-vector pipeline" in cell["note"]
    assert (cell["n_learners"], cell["n_episodes"]) == (2, 1)


def test_authors_hopper_evaluates_with_a_warmup(mirror, monkeypatch):
    """The authors' MuJoCo files ship no observation statistics: ``auto`` says what to pass, ``warmup`` works."""
    monkeypatch.setenv("DISTILLHUB_MIRROR", str(mirror))
    with pytest.raises(DistillhubError, match="--obs-norm fixed-point"):
        dh.evaluate("rl2sl/hopper-k64", n_learners=2, n_episodes=1)
    df = dh.evaluate("rl2sl/hopper-k64", obs_norm="warmup", n_learners=2, n_episodes=1, max_steps=30)
    assert list(df["n_learners"]) == [2] and "warm-up" in df["note"].iloc[0] and math.isfinite(df["mean"].iloc[0])
