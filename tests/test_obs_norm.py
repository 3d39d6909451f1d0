"""``--obs-norm fixed-point``: the observation statistics a MuJoCo dataset's own trained learners
converge to. The iteration on a synthetic map (converges, and the plain iteration's cycle is reported
as such), on a real MuJoCo environment with short runs (converges, bit-identical for a seed), its
settings, and its place on the error paths of ``distillhub eval`` (one line, exit code 2)."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from distillhub.envs.mujoco import RunningNorm
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import evaluate
from distillhub.evaluate.obsnorm import (
    DatasetStats,
    FixedPoint,
    Warmup,
    check_obs_norm,
    get_obs_norm,
    iteration_generators,
    pool,
    relative_change,
)

try:
    from test_mujoco_inputs import CLI_CASES, FAST, _check_one_line, _write_artifacts, make_dataset
except ImportError:  # run from the project root as a package
    from tests.test_mujoco_inputs import CLI_CASES, FAST, _check_one_line, _write_artifacts, make_dataset

ROOT_DATA = "reacher-k64"  # bundled: the test needs no mirror
SMALL = FixedPoint(tol=0.05, max_iter=8, steps=100, warmup_steps=50)


def frozen(mean, var, count=1.0) -> RunningNorm:
    n = RunningNorm(len(mean), torch.as_tensor(mean, dtype=torch.float64), torch.as_tensor(var, dtype=torch.float64),
                    frozen=True)
    n.count = count
    return n


class MapPlay:
    """A stand-in for the trained learners: the statistics of their "visits" are a fixed function of
    the statistics they act under, so the iteration can be checked exactly."""

    seed, n_policies = 0, 3

    def __init__(self, visit_map):
        self.visit_map = visit_map

    def warmup(self, steps):
        return frozen([0.0, 0.0], [1.0, 1.0], count=steps)

    def visit(self, norm, steps, generator):
        mean, var = self.visit_map(norm.mean, norm.var)
        return frozen(mean, var, count=steps)


TARGET_MEAN, TARGET_VAR = torch.tensor([3.0, -1.0], dtype=torch.float64), torch.tensor([4.0, 0.25], dtype=torch.float64)


def contraction(mean, var):  # halfway to the target each time: its fixed point is the target
    return TARGET_MEAN + 0.5 * (mean - TARGET_MEAN), TARGET_VAR + 0.5 * (var - TARGET_VAR)


# ---------------------------------------------------------------- the iteration

def test_plain_iteration_converges_to_the_fixed_point_of_a_contraction():
    fp = FixedPoint(tol=1e-3, max_iter=60, steps=10, warmup_steps=10, pooled=False)
    trace = fp.iterate(MapPlay(contraction))
    assert trace.converged and trace.iterations <= 12 and trace.changes[-1] < 1e-3
    assert float((trace.norm.mean - TARGET_MEAN).abs().max()) < 0.01 and trace.norm.frozen
    ratios = np.array(trace.changes[2:]) / np.array(trace.changes[1:-1])
    assert np.allclose(ratios, 0.5, atol=0.05)  # geometric: each change half the previous one
    assert trace.residuals == pytest.approx(trace.changes)  # the visits replace the statistics
    note = trace.note(3)
    assert f"replaced each iteration, from a 10-step warm-up; converged after {trace.iterations} iteration(s)" in note
    assert "of 3 learners x 10 steps" in note and "(tol 0.001)" in note


def test_pooled_iteration_moves_toward_the_fixed_point_and_settles():
    """Pooling averages every visit, as a running normaliser does: slower (the early visits' spread
    stays in the variance for a while), but it cannot flip between two states."""
    trace = FixedPoint(tol=0.1, max_iter=60, steps=10, warmup_steps=10).iterate(MapPlay(contraction))
    assert trace.converged and trace.iterations < 60 and "pooled each iteration" in trace.note(3)
    assert all(b < a for a, b in zip(trace.changes[1:], trace.changes[2:]))
    start = float((torch.zeros(2, dtype=torch.float64) - TARGET_MEAN).abs().max())
    assert float((trace.norm.mean - TARGET_MEAN).abs().max()) < start / 2


def test_a_cycle_is_reported_as_not_converged():
    a, b = (torch.zeros(2, dtype=torch.float64), torch.ones(2, dtype=torch.float64)), \
        (torch.full((2,), 5.0, dtype=torch.float64), torch.full((2,), 9.0, dtype=torch.float64))

    def flip(mean, var):  # the learners stand still under one, fall under the other (Hopper, Walker2d)
        return b if float(mean[0]) < 2.5 else a

    trace = FixedPoint(max_iter=5, pooled=False).iterate(MapPlay(flip))
    assert trace.iterations == 5 and not trace.converged
    assert "did not converge in 5 iteration(s)" in trace.note(3)


def test_relative_change_is_in_standard_deviations_and_pool_is_exact():
    old = frozen([0.0, 10.0], [1.0, 4.0])
    assert relative_change(old, frozen([0.1, 10.2], [1.0, 4.0])) == pytest.approx(0.1, rel=1e-6)  # 0.1 sd each
    assert relative_change(old, frozen([0.0, 10.0], [1.21, 4.84])) == pytest.approx(0.1, rel=1e-6)  # std x 1.1
    assert relative_change(old, old) == 0.0
    x, y = torch.randn(50, 2, dtype=torch.float64), 3 + 2 * torch.randn(70, 2, dtype=torch.float64)
    a, b = RunningNorm(2), RunningNorm(2)
    a.count = b.count = 0.0
    a.update(x), b.update(y)
    both = pool(a, b)
    all_ = torch.cat([x, y])
    torch.testing.assert_close(both.mean, all_.mean(0))
    torch.testing.assert_close(both.var, all_.var(0, unbiased=False))
    assert both.count == 120 and both.frozen


def test_iteration_seeds_come_from_the_cell_seed():
    first = [torch.rand(3, generator=g) for g in iteration_generators(7, 3)]
    again = [torch.rand(3, generator=g) for g in iteration_generators(7, 3)]
    other = [torch.rand(3, generator=g) for g in iteration_generators(8, 3)]
    assert all(torch.equal(p, q) for p, q in zip(first, again))
    assert not torch.equal(first[0], first[1]) and not torch.equal(first[0], other[0])


# ---------------------------------------------------------------- on a real environment

@pytest.fixture(scope="module")
def reacher():
    pytest.importorskip("mujoco")
    from distillhub.registry import load_dataset

    return load_dataset(ROOT_DATA)


def test_converges_on_reacher_and_is_bit_identical_for_a_seed(reacher):
    runs = [evaluate(reacher, n_learners=8, n_episodes=2, seed=3, obs_norm=SMALL, max_steps=20) for _ in range(2)]
    assert np.array_equal(runs[0].scores, runs[1].scores) and runs[0].note == runs[1].note
    assert "converged after" in runs[0].note and "8 learners x 100 steps" in runs[0].note
    other = evaluate(reacher, n_learners=8, n_episodes=2, seed=4, obs_norm=SMALL, max_steps=20)
    assert not np.array_equal(other.scores, runs[0].scores)


def test_the_statistics_are_bit_identical_and_come_from_the_learners(reacher):
    """The trace itself, twice: the same statistics to the bit, pooled from every visit."""
    from distillhub.evaluate.obsnorm import LearnerPlay

    def trace():
        res = {}

        class Spy(FixedPoint):
            def norm(self, dataset, play: LearnerPlay):
                res["trace"] = self.iterate(play)
                return res["trace"].norm, "spy"

        evaluate(reacher, n_learners=4, n_episodes=1, seed=0, max_steps=5,
                 obs_norm=Spy(tol=0.05, max_iter=3, steps=50, warmup_steps=50))
        return res["trace"]

    a, b = trace(), trace()
    assert torch.equal(a.norm.mean, b.norm.mean) and torch.equal(a.norm.var, b.norm.var) and a.changes == b.changes
    visits = 4 * 51 * a.iterations  # 4 learners x (reset + 50 steps) per iteration, on top of the warm-up's
    warm = a.norm.count - 1e-4 - visits
    assert warm >= 4 and abs(warm - round(warm)) < 1e-6
    assert torch.isfinite(a.norm.mean).all() and (a.norm.var >= 0).all()


def test_warmup_results_are_unchanged_by_the_objects(reacher):
    """``warmup`` by name and as ``Warmup(steps)`` are the same cell."""
    by_name = evaluate(reacher, n_learners=4, n_episodes=2, obs_norm="warmup", warmup_steps=30, max_steps=10)
    by_obj = evaluate(reacher, n_learners=4, n_episodes=2, obs_norm=Warmup(30), max_steps=10)
    assert np.array_equal(by_name.scores, by_obj.scores) and by_name.note == by_obj.note


# ---------------------------------------------------------------- settings and the API

def test_names_mappings_and_bad_settings():
    hopper = make_dataset()
    assert isinstance(get_obs_norm("auto", hopper), DatasetStats)
    assert get_obs_norm("fixed-point", hopper, warmup_steps=200) == FixedPoint(warmup_steps=200)
    assert get_obs_norm({"method": "fixed-point", "tol": 0.005, "max_iter": 3}, hopper) == FixedPoint(tol=0.005, max_iter=3)
    assert get_obs_norm({"method": "warmup", "steps": 10}, hopper) == Warmup(10)
    for bad, match in [
        ({"method": "fixed-point", "tol": -1}, "tol must be a positive number"),
        ({"method": "fixed-point", "max_iter": 0}, "max_iter must be a positive integer"),
        ({"method": "fixed-point", "iters": 3}, "unknown setting.*iters"),
        ({"method": "dataset", "tol": 3}, "`method` must be warmup or fixed-point"),
        ("fixedpoint", "--obs-norm must be one of auto, dataset, warmup, fixed-point"),
    ]:
        with pytest.raises(DistillhubError, match=match):
            get_obs_norm(bad, hopper)
    no_stats = make_dataset(stats=False)
    with pytest.raises(DistillhubError, match="pass --obs-norm fixed-point"):
        check_obs_norm("auto", no_stats)
    with pytest.raises(DistillhubError, match="has no obs_mean/obs_var; pass --obs-norm fixed-point"):
        check_obs_norm("dataset", no_stats)
    check_obs_norm("fixed-point", no_stats)
    from distillhub.registry import load_dataset

    with pytest.raises(DistillhubError, match="--obs-norm fixed-point is for MuJoCo datasets"):
        check_obs_norm(FixedPoint(), load_dataset("cartpole-2d-k3"))


def test_api_evaluate_takes_obs_norm_max_steps_and_random_agent():
    pytest.importorskip("mujoco")
    import distillhub as dh

    df = dh.evaluate(make_dataset(stats=False), n_learners=2, n_episodes=1, max_steps=5, random_agent=True,
                     obs_norm=FixedPoint(max_iter=2, steps=10, warmup_steps=10))
    assert list(df["distribution"]) == ["lambda", "random-agent"]
    assert "fixed point of the learners' visited-state mean/var" in df["note"].iloc[0]
    assert "of 2 learners x 10 steps" in df["note"].iloc[0]
    with pytest.raises(DistillhubError, match="ships no observation statistics"):
        dh.evaluate(make_dataset(stats=False), n_learners=2, n_episodes=1)
    with pytest.raises(DistillhubError, match="--obs-norm warmup is for MuJoCo datasets"):
        dh.evaluate("cartpole-2d-k3", n_learners=2, n_episodes=1, obs_norm="warmup")


# ---------------------------------------------------------------- the CLI's error paths

@pytest.fixture(scope="module")
def artifacts(tmp_path_factory):
    d = tmp_path_factory.mktemp("obs-norm-inputs")
    _write_artifacts(d)
    make_dataset(stats=False).save(d / "no-stats")
    return d


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_fixed_point_keeps_the_bad_input_lines(artifacts, case, capsys, monkeypatch):
    """Every bad input of tests/test_mujoco_inputs.py gets the same one line with --obs-norm fixed-point."""
    from distillhub.cli import main

    monkeypatch.delenv("DISTILLHUB_DEBUG", raising=False)
    folder, extra, _ = CLI_CASES[case]
    rc = main(["eval", str(artifacts / folder), *extra, "--obs-norm", "fixed-point", *FAST])
    captured = capsys.readouterr()
    assert captured.out == ""
    _check_one_line(rc, captured.err, case)


@pytest.mark.parametrize(("args", "line"), [
    ([], ("dataset `test/hopper` ships no observation statistics (obs_mean/obs_var); pass --obs-norm fixed-point to "
         "estimate them from the states its trained learners visit, or --obs-norm warmup for a quicker warm-up with "
         "a running normaliser, before scoring")),
    (["--obs-norm", "dataset"], ("dataset `test/hopper` has no obs_mean/obs_var; pass --obs-norm fixed-point (or "
                                "warmup) to estimate them")),
])
def test_missing_statistics_get_one_line(artifacts, args, line, capsys, monkeypatch):
    from distillhub.cli import main

    monkeypatch.delenv("DISTILLHUB_DEBUG", raising=False)
    rc = main(["eval", str(artifacts / "no-stats"), *args, *FAST])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and err.strip().splitlines() == [f"distillhub eval: error: {line}"]


def test_cli_fixed_point_on_a_cartpole_dataset_and_a_bad_choice(capsys, monkeypatch):
    from distillhub.cli import main

    monkeypatch.delenv("DISTILLHUB_DEBUG", raising=False)
    rc = main(["eval", "cartpole-2d-k3", "--obs-norm", "fixed-point", *FAST])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip().splitlines() == [
        ("distillhub eval: error: --obs-norm fixed-point is for MuJoCo datasets (normalised observations); "
        "`cartpole-2d-k3` is a cartpole dataset: drop --obs-norm")]
    with pytest.raises(SystemExit) as info:
        main(["eval", "cartpole-2d-k3", "--obs-norm", "fixedpoint"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "'fixed-point'" in err


def test_cli_fixed_point_runs_and_says_so(artifacts, capsys, monkeypatch):
    """``--obs-norm fixed-point`` reaches the iteration; its defaults (8 x 1000 steps) are shortened
    here to keep the test fast."""
    pytest.importorskip("mujoco")
    from distillhub.cli import main

    module = sys.modules["distillhub.evaluate.obsnorm"]
    named = module.get_obs_norm
    short = FixedPoint(max_iter=2, steps=20, warmup_steps=20)
    monkeypatch.setattr(module, "get_obs_norm", lambda v, ds, **kw: short if v == "fixed-point" else named(v, ds, **kw))
    rc = main(["eval", str(artifacts / "no-stats"), "--obs-norm", "fixed-point", *FAST])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "note: observation normalisation: fixed point of the learners' visited-state mean/var" in out
    assert "of 2 learners x 20 steps" in out
