"""Fidelity, issue 32: a ground truth worth ranking (spread, random agent, noise ceiling, two targets), a
parameter-matched space, size-controlled metrics, the proxies meant to survive scale (inner-lr calibration,
k-step training, longer episodes, two free combinations), the card's fidelity block, determinism and bad
input. Sizes are tiny; the studies these measure are definitions in eval/ for a free CPU."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from scipy import stats

import distillhub as dh
from distillhub.cli import main
from distillhub.errors import InvalidSettingsError
from distillhub.evaluate.core import evaluate, evaluate_random
from distillhub.families.cartpole import cartpole_task
from distillhub.fidelity.budget import ParamBudget, sample_within
from distillhub.fidelity.groundtruth import cache_dir, curve_area, ground_truth
from distillhub.fidelity.metrics import (
    METRICS,
    _rankdata,
    binned_spearman,
    param_bins,
    partial_spearman,
    rank_metrics,
)
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.proxies import (
    LR_GRID,
    KStepDataset,
    binned_ranks,
    calibrated_scores,
    evaluate_calibrated,
    horizon_scores,
    k_step_dataset,
    one_step_scores,
    parse_lr_grid,
    rank_average,
    with_inner_lr,
)
from distillhub.fidelity.study import (
    TARGETS,
    FidelitySettings,
    fidelity_card_block,
    run_fidelity,
    settings_from_mapping,
)
from distillhub.learners.space import load_space
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import LearnerBatch
from distillhub.registry import load_dataset

ROOT = Path(__file__).resolve().parents[1]
TASK = cartpole_task(2)
TINY = PPOConfig(n_envs=8, n_steps=32, minibatch=128, policy_epochs=1)  # few steps of Python per PPO step
CELLS = {"n_learners": 2, "n_episodes": 2, "seed": 3}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def ds():
    return dh.load("cartpole-2d-k3")


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


# ------------------------------------------------------------------------------------- parameter budget
def test_param_budget_parses_and_refuses():
    assert ParamBudget.parse("5000") == ParamBudget(5000, 0.15)
    assert ParamBudget.parse("5_000:0.1") == ParamBudget(5000, 0.1)
    assert ParamBudget.parse({"target": 300, "tolerance": 0.2}) == ParamBudget(300, 0.2)
    assert ParamBudget.parse(None) is None and ParamBudget.parse(ParamBudget(7)) == ParamBudget(7)
    b = ParamBudget(1000, 0.15)
    assert (b.low, b.high) == (850, 1150) and 850 in b and 1151 not in b and b.describe() == "1000 +- 15%"
    for bad in ("", "  ", "x", "5000:y", "0", "-5", "5000:1.5", "5000:-0.1", "5000:nan", {"tolerance": 0.1},
                {"target": 10, "tol": 0.1}, 2.5, [10]):
        with pytest.raises(InvalidSettingsError):
            ParamBudget.parse(bad)


def test_sample_within_is_the_in_budget_part_of_the_spaces_stream():
    space, budget = load_space("mlp"), ParamBudget(5000, 0.15)
    specs, draws = sample_within(space, 12, 7, budget, TASK)
    assert len(specs) == 12 and len({str(s) for s in specs}) == 12
    assert all(s.n_params(TASK.obs_dim, TASK.n_actions) in budget for s in specs)
    assert len({s.L for s in specs}) > 1 and len({s.act for s in specs if s.L}) > 1  # depth and activation still vary
    stream = space.sample(draws, 7)  # the same seed stream, unique, in order
    assert [s for s in stream if s.n_params(TASK.obs_dim, TASK.n_actions) in budget][:12] == specs
    assert sample_within(space, 12, 7, budget, TASK) == (specs, draws)  # deterministic


def test_unsatisfiable_budgets_are_one_line(tmp_path, capsys):
    space = load_space("mlp")
    with pytest.raises(InvalidSettingsError, match=r"no architecture of space mlp has 10 \+- 15% parameters on "
                                                   r"cartpole-2d \(the fewest: 36"):
        sample_within(space, 3, 0, ParamBudget(10), TASK, max_draws=2000)
    with pytest.raises(InvalidSettingsError, match="the most"):
        sample_within(space, 3, 0, ParamBudget(10**9), TASK, max_draws=2000)
    small = load_space({"name": "two", "L": [1], "h": [8, 9], "act": ["tanh"], "init": ["xavier"]})
    with pytest.raises(InvalidSettingsError, match="only 1 distinct"):  # h = 8: 108 params; h = 9: 121
        sample_within(small, 2, 0, ParamBudget(108, 0.05), TASK, max_draws=200)
    flags = ["--n-archs", "3", "--ppo-steps", "64", "--no-progress", "--out", str(tmp_path / "o")]
    assert "the fewest: 36" in _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--param-budget", "10", *flags])
    for bad in ("", "10:2", "abc"):
        assert "--param-budget" in _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--param-budget", bad, *flags])
    assert not (tmp_path / "o").exists()  # refused before anything ran


# ------------------------------------------------------------------------------------- metrics
def test_rankdata_is_scipys():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 50):
        a = rng.integers(0, 4, n).astype(float)
        np.testing.assert_array_equal(_rankdata(a), stats.rankdata(a))
    assert np.isnan(_rankdata(np.array([1.0, np.nan]))).all()


def test_partial_spearman_is_the_correlation_of_rank_residuals():
    rng = np.random.default_rng(1)
    size = rng.lognormal(7, 2, 60)
    truth = np.log(size) + rng.normal(size=60)
    proxy = np.log(size) + 0.5 * truth + rng.normal(size=60)
    rp, rt, rc = (stats.rankdata(v) for v in (proxy, truth, size))
    X = np.stack([np.ones(60), rc], axis=1)
    res = [r - X @ np.linalg.lstsq(X, r, rcond=None)[0] for r in (rp, rt)]
    assert partial_spearman(proxy, truth, size) == pytest.approx(np.corrcoef(*res)[0, 1], abs=1e-12)
    assert partial_spearman(proxy, truth, np.log(size)) == partial_spearman(proxy, truth, size)  # ranks: log or not
    assert stats.spearmanr(proxy, truth).statistic > partial_spearman(proxy, truth, size) > 0  # size explained part
    assert math.isnan(partial_spearman(size, truth, size))  # the parameter count controls for itself: undefined


def test_bins_and_binned_rho():
    n = np.array([10, 20, 30, 40, 100, 200, 300, 400, 1000, 2000, 3000, 4000])
    labels = param_bins(n, 3)
    assert labels.tolist() == [0] * 4 + [1] * 4 + [2] * 4
    assert param_bins(np.array([5, 5, 5, 5]), 4).tolist() == [3, 3, 3, 3]  # equal counts share a bin
    truth = np.arange(12.0)
    proxy = np.array([1, 2, 3, 4, 4, 3, 2, 1, 1, 2, 3, 4], dtype=float)  # right, reversed, right within bins
    mean, within = binned_spearman(proxy, truth, labels)
    assert within == {0: pytest.approx(1.0), 1: pytest.approx(-1.0), 2: pytest.approx(1.0)}
    assert mean == pytest.approx(1 / 3)
    m = rank_metrics(proxy, truth, size=n, bins=labels)
    assert set(m) == set(METRICS) and m["spearman_binned"] == pytest.approx(1 / 3)
    assert set(rank_metrics(proxy, truth)) == set(METRICS) - {"partial_spearman", "spearman_binned"}  # no sizes


def test_free_combinations():
    one, size = np.array([3.0, np.nan, 1.0, 2.0]), np.array([10, 40, 30, 20])
    np.testing.assert_array_equal(rank_average(one, size), [(4 + 1) / 2, (1 + 4) / 2, (2 + 3) / 2, (3 + 2) / 2])
    labels = np.array([0, 0, 1, 1])
    np.testing.assert_allclose(binned_ranks(one, labels), [2 / 3, 1 / 3, 1 + 1 / 3, 1 + 2 / 3])  # NaN ranks last


# ------------------------------------------------------------------------------------- ground truth: the curve's area
def test_curve_area_and_old_cache_entries(isolated_cache):
    assert curve_area([float("nan"), 10.0, float("nan"), 30.0]) == pytest.approx((10 + 10 + 30) / 3)
    assert math.isnan(curve_area([])) and math.isnan(curve_area([float("nan")])) and curve_area([None, 4.0]) == 4.0
    spec = LearnerSpec(L=1, h=8)
    kw = {"seeds": [0], "env_steps": 2 * TINY.rollout_steps, "config": TINY, "episodes": 2}
    fresh = ground_truth(TASK, [spec], **kw)
    entry_file = next(cache_dir(TASK).glob("*.json"))
    entry = json.loads(entry_file.read_text())
    assert fresh["auc"].iloc[0] == pytest.approx(curve_area(entry["train_returns"]))
    del entry["train_returns"]  # an entry as an older writer might have left it: still readable, no curve
    entry_file.write_text(json.dumps(entry))
    old = ground_truth(TASK, [spec], **kw)
    assert old["cached"].all() and old["score"].iloc[0] == fresh["score"].iloc[0] and math.isnan(old["auc"].iloc[0])


# ------------------------------------------------------------------------------------- proxies
def test_lr_grids():
    assert parse_lr_grid("1/16,1/4,1,4,16") == LR_GRID == parse_lr_grid("default")
    assert parse_lr_grid([0.5, 2]) == (0.5, 2.0) and parse_lr_grid("off") == () == parse_lr_grid([])
    for bad in ("0,1", "1,-4", "1,nan", "inf", "1/0", "x", "", "1,,2", [0], [1, 1], 5):
        with pytest.raises(InvalidSettingsError):
            parse_lr_grid(bad)


def test_bad_grids_and_steps_are_one_line(capsys, tmp_path):
    flags = ["--n-archs", "3", "--ppo-steps", "64", "--no-progress", "--out", str(tmp_path / "o")]
    for grid in ("0,1", "1,-2", "1,inf"):
        assert "multiplier" in _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--lr-grid", grid, *flags])
    assert "--k-steps" in _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--k-steps", "1", *flags])
    assert "--k-steps" in _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--k-steps", "11", *flags])
    assert "--calibrate-lr" in _one_line_error(capsys, ["eval", "cartpole-2d-k3", "--calibrate-lr", "0,1", "--no-progress"])
    for kw in ({"lr_grid": [0.0]}, {"k_steps": 1}, {"horizon": -1}, {"min_ceiling": 1.5}, {"noise_ceiling": "yes"}):
        with pytest.raises(InvalidSettingsError):
            FidelitySettings(**kw)


def test_one_seed_asked_for_a_noise_ceiling_is_one_line(capsys, tmp_path):
    with pytest.raises(InvalidSettingsError, match="two or more PPO seeds"):
        FidelitySettings(seeds=1, noise_ceiling="required")
    assert FidelitySettings(seeds=1).noise_ceiling == "auto"  # not asked for: a one-seed study still runs
    err = _one_line_error(capsys, ["fidelity", "cartpole-2d-k3", "--seeds", "1", "--noise-ceiling", "required",
                                   "--n-archs", "3", "--no-progress", "--out", str(tmp_path / "o")])
    assert "noise ceiling needs two or more" in err


def test_calibration_is_the_best_of_the_evaluators_cells(ds):
    specs = [LearnerSpec(L=0), LearnerSpec(L=1, h=16, act="relu")]
    one = one_step_scores(ds, specs, **CELLS)
    grid = (0.25, 1.0, 4.0)
    best, mult, per = calibrated_scores(ds, specs, grid, one_step=one, **CELLS)
    np.testing.assert_array_equal(per[1], one)  # multiplier 1: the one-step score itself
    quarter = dataclasses.replace(ds, inner_lr=ds.inner_lr * 0.25)
    cell = evaluate(quarter, str(specs[1]), **CELLS)  # the evaluator's own cell on a dataset of a quarter the lr
    assert per[0][1] == pytest.approx(float(cell.scores.mean()))
    np.testing.assert_array_equal(best, np.nanmax(per, axis=0))
    assert all(per[grid.index(m), i] == best[i] for i, m in enumerate(mult))
    assert with_inner_lr(ds, 1.0) is ds and float(with_inner_lr(ds, 4.0).inner_lr) == pytest.approx(4 * float(ds.inner_lr))


def test_k_steps_train_k_sgd_steps(ds):
    assert k_step_dataset(ds, 1) is ds
    with pytest.raises(InvalidSettingsError):
        k_step_dataset(ds, 11)
    three = k_step_dataset(ds, 3)
    assert isinstance(three, KStepDataset) and three.steps == 3 and torch.equal(three.x, ds.x)
    specs = [LearnerSpec(L=1, h=8), LearnerSpec(L=2, h=5, act="relu")]
    batch = LearnerBatch.init(specs, TASK.obs_dim, TASK.n_actions, torch.Generator().manual_seed(0))
    small = dataclasses.replace(three, inner_lr=three.inner_lr * 0.01)  # a step that stays finite
    by_hand = batch
    for _ in range(3):
        by_hand = by_hand.trained(ds.x, ds.y, small.inner_lr)
    for p, q in zip(small.train(batch).param_stacks, by_hand.param_stacks):
        assert all(torch.equal(a, b) for a, b in zip(p, q))
    # continuous control: the evaluator's one closed-form log-std step from the adjusted label is k steps
    y, lr, k = torch.tensor([[0.5, -1.0]]), 0.3, 4
    a = 2 * lr / y.numel()
    want = torch.zeros_like(y)
    for _ in range(k):
        want = want - lr * 2 * (want - y) / y.numel()
    label = y * ((1 - (1 - a) ** k) / a)
    torch.testing.assert_close(0.0 - lr * 2.0 * (0.0 - label) / y.numel(), want)


def test_longer_episodes_break_the_ties_of_the_500_cap(ds):
    """Two architectures whose learners all last the 500 steps of cart-pole: tied at the cap, told apart when
    the same learners play episodes of up to 2,000 steps."""
    specs = [LearnerSpec(L=2, h=128), LearnerSpec(L=3, h=64)]
    cells = {"n_learners": 3, "n_episodes": 3, "seed": 0}
    capped = one_step_scores(ds, specs, **cells)
    longer = horizon_scores(ds, specs, 2000, **cells)
    assert capped == [500.0, 500.0]  # a tie: "the top by one-step score" cannot choose
    assert longer[0] != longer[1] and min(longer) > 500  # the tie is gone, and both outlast the cap


def test_evaluate_calibrated_keeps_each_architectures_best(ds, capsys):
    grid = (0.25, 1.0)
    rows = evaluate_calibrated([ds], ["space:mlp"], n_learners=4, n_episodes=2, seed=1, grid=grid)
    assert rows["distribution"].tolist() == ["space:mlp (lr calibrated)"] and "2 evaluations" in rows["note"].iloc[0]
    plain = [evaluate(with_inner_lr(ds, m), "space:mlp", n_learners=4, n_episodes=2, seed=1) for m in grid]
    per = np.stack([c.scores for c in plain])  # every learner its own architecture here
    assert len(set(plain[0].specs)) == 4 and np.isfinite(per).all()
    want = np.where(per[0] > per[1], per[0], per[1])  # equal: the dataset's own lr
    assert rows["mean"].iloc[0] == pytest.approx(want.mean())
    assert main(["eval", "cartpole-2d-k3", "--dist", "mlp(L=1,h=8,act=relu)", "--agents", "2", "--episodes", "1",
                 "--calibrate-lr", "1/4,1", "--no-progress"]) == 0
    assert "(lr calibrated)" in capsys.readouterr().out


# ------------------------------------------------------------------------------------- the study
STUDY = {"n_archs": 4, "seeds": 2, "ppo_steps": 8 * TINY.rollout_steps, "gt_episodes": 2, "learners": 1, "episodes": 2,
         "bootstrap": 20, "lr_grid": (0.25, 1.0, 4.0), "k_steps": 2, "horizon": 600, "bins": 2,
         "param_budget": ParamBudget(5000, 0.3), "small_step": 1 / 64}


def test_a_study_is_bit_for_bit_deterministic_and_says_how_far_to_trust_it(tmp_path, monkeypatch):
    """4 architectures x 2 seeds x 2,048 PPO steps, twice, each with an empty cache (the PPO trained again): the
    same tables, bit for bit; the table has both targets; the ground truth reports its spread, the random agent,
    its share above it and the noise ceiling; a card block comes from it."""
    results, texts = [], []
    for i in range(2):
        monkeypatch.setenv("DISTILLHUB_CACHE", str(tmp_path / f"cache{i}"))
        res = run_fidelity("cartpole-2d-k3", ppo=TINY, **STUDY)
        res.write(tmp_path / f"out{i}")
        results.append(res)
        texts.append({n: (tmp_path / f"out{i}" / n).read_bytes() for n in ("fidelity.md", "fidelity-archs.csv")})
    a, b = results
    assert a.metrics.drop(columns="seconds").equals(b.metrics.drop(columns="seconds")) and a.archs.equals(b.archs)
    assert a.table().equals(b.table()) and texts[0] == texts[1] and a.summary() == b.summary()
    assert fidelity_card_block(a) == fidelity_card_block(b)

    # the parameter-matched space
    assert all(3500 <= n <= 6500 for n in a.archs["n_params"]) and a.draws >= 4
    # both targets, every proxy, every metric
    assert set(a.metrics["target"]) == set(TARGETS) and set(a.metrics["metric"]) == set(METRICS)
    assert {"one_step", "lr_calibrated", "small_step", "k_step", "long_horizon", "combo_rank", "combo_binned",
            "combo_zero", "random_data", "n_params", "flops", "synflow", "noise_ceiling"} == set(a.metrics["key"])
    # the cheap combination: each architecture's mean rank by the small-step proxy and by synflow (NaN last)
    ranks = [stats.rankdata(np.where(np.isfinite(v), v, -np.inf)) for v in (a.archs["small_step"], a.archs["synflow"])]
    assert a.archs["combo_zero"].tolist() == ((ranks[0] + ranks[1]) / 2).tolist()
    # the small-step proxy is the evaluator's one-step cell at the dataset's inner lr x 1/64
    specs = [LearnerSpec.parse(x) for x in a.archs["spec"]]
    small = one_step_scores(with_inner_lr(load_dataset("cartpole-2d-k3"), 1 / 64), specs, n_learners=1, n_episodes=2)
    assert a.archs["small_step"].tolist() == small and "one-step, inner lr x0.015625" in a.table().index
    table = a.table()
    assert table.index[0] == "one-step score" and list(table["target"].unique()) == list(TARGETS.values())
    assert {"2-step score", "one-step, 600-step episodes", "partial rho | params"} <= {*table.index, *table.columns}
    assert {"gt_auc_mean", "gt_auc_seed0", "gt_auc_seed1", "lr_best", "size_bin"} <= set(a.archs.columns)
    # the ground truth's own quality
    random_agent = float(evaluate_random(TASK, n_agents=4, n_episodes=2, seed=0).scores.mean())
    assert a.random_agent == random_agent
    t = a.truth_summary().set_index("target").loc["return at budget"]
    assert t["min"] == a.archs["gt_mean"].min() and t["max"] == a.archs["gt_mean"].max()
    assert t["share above random"] == (a.archs["gt_mean"] > random_agent).mean() and t["noise ceiling"] == a.ceiling()
    assert "Ground-truth spread" in a.notes()[1] and "Parameter-matched space" in a.notes()[2]
    md = (tmp_path / "out0" / "fidelity.md").read_text()
    assert "## The ground truth" in md and "## Rho within parameter-count bins" in md and "learning-curve area" in md

    # the headline follows the noise ceiling
    c = a.ceiling()
    strict = dataclasses.replace(a, settings=dataclasses.replace(a.settings, min_ceiling=min(1.0, max(c + 0.01, 0.0))))
    if c < 1.0:
        assert f"ground truth too noisy to rank (noise ceiling {c:.2f} < " in strict.summary()
        assert "rho =" not in strict.summary() and not strict.trusted()
    lax = dataclasses.replace(a, settings=dataclasses.replace(a.settings, min_ceiling=0.0))
    assert "Spearman rho = " in lax.summary() and lax.trusted()

    # the card's block: plain data that YAML writes and reads back
    block = fidelity_card_block(lax, study="eval/fidelity_matched.yaml")
    assert yaml.safe_load(yaml.safe_dump(block)) == block
    row = a._row("one_step")
    assert block["study"] == "eval/fidelity_matched.yaml" and block["spearman"]["value"] == round(row.value, 3)
    assert block["ground_truth"]["noise_ceiling"] == round(c, 3) and block["ground_truth"]["trusted"] is True
    assert block["param_budget"] == {"target": 5000, "tolerance": 0.3}
    assert block["best_proxy"]["key"] == lax.best_proxy(baselines=False)[0] and block["best_proxy"]["key"] not in (
        "n_params", "flops", "synflow", "random_data") and block["best_proxy"]["target"] == "return at budget"
    assert set(block) >= {"ground_truth", "spearman", "partial_spearman", "top_k", "best_proxy"}


def test_study_definitions_parse():
    """The long studies (not run here): each parses, names its dataset and says what it costs."""
    for name, budget in (("fidelity_gt", None), ("fidelity_matched", 5000), ("fidelity_idp_matched", 5000)):
        path = ROOT / "eval" / f"{name}.yaml"
        text = path.read_text()
        d = yaml.safe_load(text)
        settings, _ = settings_from_mapping(d["fidelity"], where=str(path))
        assert d["kind"] == "fidelity" and len(d["datasets"]) == 1 and settings.seeds >= 3
        assert (settings.param_budget.target if settings.param_budget else None) == budget
        # the expected cost, from a measured per-policy cost
        assert ("hours" in text or " h " in text) and ("per 1k" in text or " s a policy" in text)


def test_a_card_block_prints_in_a_few_lines():
    """What `distillhub show` prints for a card's `fidelity` block, from the builder's shape or a hand-written one."""
    from distillhub.fidelity.study import format_card_block

    block = {"study": "eval/fidelity_matched.yaml", "spearman": {"value": 0.42, "ci": [0.3, 0.55]},
             "partial_spearman": 0.21, "top_k": {"top1_pct_of_best": 96.0},
             "ground_truth": {"protocol": "batched-ppo-v1", "task": "cartpole-2d", "ppo_steps": 400000, "seeds": 3,
                              "return": {"min": 20.0, "median": 210.0, "max": 480.0}, "random_agent": 19.2,
                              "share_above_random": 0.97, "noise_ceiling": 0.91, "min_ceiling": 0.8, "trusted": True},
             "best_proxy": {"name": "one-step, inner lr calibrated", "spearman": 0.61, "partial_spearman": 0.33}}
    text = format_card_block(block)
    assert text.splitlines() == [
        ("fidelity (eval/fidelity_matched.yaml): one-step Spearman rho 0.42 [0.30, 0.55], partial | params 0.21, top-1 "
        "96% of best"),
        ("  ground truth: PPO 400,000 steps x 3 seeds on cartpole-2d (batched-ppo-v1), returns 20 to 480 (median 210), "
        "97% above the random agent (19.2), noise ceiling 0.91"),
        "  best proxy: one-step, inner lr calibrated (rho 0.61, partial | params 0.33)"]
    noisy = format_card_block({**block, "ground_truth": {**block["ground_truth"], "noise_ceiling": 0.62, "trusted": False}})
    assert "too noisy to rank (noise ceiling 0.62 < 0.8)" in noisy and "0.42" not in noisy.splitlines()[0]
    area = format_card_block({**block, "spearman_auc": 0.25, "ground_truth": {**block["ground_truth"],
                                                                             "noise_ceiling_auc": 0.84}})
    assert "  learning-curve area (how fast PPO learns): one-step rho 0.25, noise ceiling 0.84" in area.splitlines()
    assert format_card_block({"spearman_one_step": 0.42}).startswith("fidelity (a study): one-step Spearman rho —")
    assert format_card_block("odd") == "fidelity: 'odd'"
