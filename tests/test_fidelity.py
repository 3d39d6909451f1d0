"""Fidelity (issue 12): search spaces as data, batched PPO ground truth (the same policy in a batch as
alone), its cache, rank metrics with bootstrap intervals, the study, its command, table and API, and
the Optuna NAS example. Sizes are tiny: the 200-architecture study is a command for a free CPU."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import distillhub as dh
from distillhub.cli import main
from distillhub.errors import DistillhubError, InvalidSettingsError, InvalidSpecError, UnsupportedTaskError
from distillhub.families import TaskFamily, register_family
from distillhub.families.cartpole import cartpole_task
from distillhub.fidelity.batched_ppo import BatchedPPO, train_policies
from distillhub.fidelity.groundtruth import cache_dir, ground_truth
from distillhub.fidelity.metrics import METRICS, bootstrap_metrics, noise_ceiling, rank_metrics, seed_splits
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.proxies import one_step_scores, random_dataset, synflow
from distillhub.fidelity.study import FidelitySettings, run_fidelity
from distillhub.learners.distributions import get_distribution
from distillhub.learners.space import SearchSpace, load_space
from distillhub.learners.spec import LearnerSpec
from distillhub.tasks import Task

ROOT = Path(__file__).resolve().parents[1]
TASK = cartpole_task(2)
TINY = PPOConfig(n_envs=2, n_steps=32, minibatch=32, policy_epochs=2)
TINY_STEPS = 2 * TINY.rollout_steps  # two rollouts
TINY_STUDY = {"n_archs": 5, "ppo_steps": TINY_STEPS, "seeds": 2, "gt_episodes": 2, "learners": 2, "episodes": 2,
              "bootstrap": 50}
TINY_FLAGS = ["--n-archs", "5", "--ppo-steps", str(TINY_STEPS), "--seeds", "2", "--gt-episodes", "2", "--learners", "2",
              "--episodes", "2", "--bootstrap", "50", "--n-envs", "2", "--n-steps", "32", "--minibatch", "32",
              "--policy-epochs", "2", "--no-progress"]
A = LearnerSpec(L=2, h=24, act="elu", init="default")
B = LearnerSpec(L=1, h=7, act="relu", init="kaiming", out_gain=1.0)
C = LearnerSpec(L=0, init="xavier")
D = LearnerSpec(L=3, h=13, act="linear")


@pytest.fixture(autouse=True)
def one_thread():
    """Bit-identity holds on one torch thread (the trainer sets it itself; the tests' own runs too)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


# ------------------------------------------------------------------------------------- spaces
def test_builtin_mlp_space_is_the_issues_space():
    space = load_space("mlp")
    assert space.dims["L"].low == 0 and space.dims["L"].high == 4
    assert (space.dims["h"].low, space.dims["h"].high, space.dims["h"].log) == (8, 512, True)
    assert set(space.dims["act"].values) == {"tanh", "relu", "elu", "leaky_relu", "identity"}
    assert set(space.dims["init"].values) == {"orthogonal", "xavier", "kaiming", "default"}
    assert "out_gain" in space.dims
    specs = space.sample(300, seed=1)
    assert {s.L for s in specs} == {0, 1, 2, 3, 4}
    widths = [s.h for s in specs if s.L]
    assert min(widths) >= 8 and max(widths) <= 512
    assert np.median(widths) < 100  # log scale: the median is near sqrt(8 * 512) = 64, not 260
    assert {s.act for s in specs if s.L} == {"tanh", "relu", "elu", "leaky_relu", "linear"}
    assert {s.init for s in specs} == {"orthogonal", "xavier", "kaiming", "default"}


def test_sampling_is_deterministic_unique_and_extends():
    space = load_space("mlp")
    a, b = space.sample(40, seed=3), space.sample(40, seed=3)
    assert a == b and space.sample(40, seed=4) != a
    assert space.sample(60, seed=3)[:40] == a  # more architectures extend fewer
    ids = [str(s) for s in a]
    assert len(set(ids)) == len(ids)
    assert all(LearnerSpec.parse(i) == s for i, s in zip(ids, a))  # the id is the spec string, round-tripped
    assert all(s in space for s in a)
    assert all(s.h == 64 and s.act == "tanh" for s in a if s.L == 0)  # one id per L = 0 architecture


def test_space_from_yaml_file_and_dict(tmp_path):
    text = "name: small\nL: [1, 2]\nh: {low: 16, high: 64, log: true}\nact: [tanh, identity]\ninit: kaiming\nout_gain: {low: 0.01, high: 1.0, log: true}\n"
    (tmp_path / "small.yaml").write_text(text)
    space = load_space(tmp_path / "small.yaml")
    assert space.name == "small" and space.size() == math.inf
    specs = space.sample(10, seed=0)
    assert all(s.L in (1, 2) and 16 <= s.h <= 64 and s.init == "kaiming" and 0.01 <= s.out_gain <= 1.0 for s in specs)
    assert {s.act for s in specs} <= {"tanh", "linear"}  # identity is stored as linear
    assert load_space(space.to_dict()).sample(10, seed=0) == specs  # to_dict round-trips
    nested = tmp_path / "def.yaml"
    nested.write_text(yaml.safe_dump({"space": yaml.safe_load(text)}))
    assert load_space(nested).sample(3, seed=0) == specs[:3]


def test_space_size_counts_distinct_architectures():
    space = SearchSpace.from_dict({"L": [0, 1], "h": [8, 16], "act": ["tanh", "relu"], "init": ["xavier", "default"]})
    assert space.size() == 2 + 2 * 2 * 2  # L = 0 ignores h and act
    assert len(space.sample(10, seed=0)) == 10
    with pytest.raises(InvalidSpecError, match="holds only 10"):
        space.sample(11, seed=0)
    assert len(space.sample(30, seed=0, unique=False)) == 30


@pytest.mark.parametrize("bad, match", [
    ({}, "empty"),
    ({"name": "x"}, "empty"),
    ({"depth": [1]}, "unknown field"),
    ({"L": {"low": 0}}, "range"),
    ({"L": {"low": 3, "high": 1}}, "above high"),
    ({"L": {"low": 0.5, "high": 2}}, "integer"),
    ({"h": {"low": 0, "high": 64, "log": True}}, "log range"),
    ({"h": {"low": 8, "high": 64, "log": "yes"}}, "log must be"),
    ({"act": ["tanh", "gelu"]}, "not a valid learner"),
    ({"act": []}, "empty"),
    ({"act": ["relu", "relu"]}, "twice"),
    ({"act": {"low": 1, "high": 2}}, "list of choices"),
    ({"init": ["he"]}, "not a valid learner"),
    ({"out_gain": [0.0]}, "not a valid learner"),
    ({"L": [-1]}, "not a valid learner"),
    ({"family": "transformer", "L": [1]}, "unknown family"),
    ([1, 2], "mapping"),
])
def test_malformed_spaces_are_refused(bad, match):
    with pytest.raises(InvalidSpecError, match=match):
        SearchSpace.from_dict(bad)


def test_unknown_space_name_and_bad_yaml(tmp_path):
    with pytest.raises(InvalidSpecError, match="did you mean `mlp`"):
        load_space("mlpp")
    (tmp_path / "broken.yaml").write_text("L: [0\n")
    with pytest.raises(InvalidSpecError, match="not valid YAML"):
        load_space(tmp_path / "broken.yaml")
    with pytest.raises(InvalidSpecError, match="not found"):
        load_space(tmp_path / "missing.yaml")


def test_nature_cnn_space_and_spec():
    space = load_space("nature-cnn")
    specs = space.sample(space.size(), seed=0)
    assert len(specs) == 48 and all(s.family == "nature_cnn" for s in specs)
    for s in specs:
        assert LearnerSpec.parse(str(s)) == s and "L=" not in str(s)
    assert LearnerSpec.parse("nature_cnn()").act == "relu"  # alpha_a's own activation
    with pytest.raises(InvalidSpecError, match="fixed shape"):
        LearnerSpec.parse("nature_cnn(L=3)")
    from distillhub.learners.cnn import CNNBatch

    elu = CNNBatch.init([LearnerSpec.parse("nature_cnn(act=elu,init=kaiming)")] * 2, 6, torch.Generator().manual_seed(0))
    relu = CNNBatch.init([LearnerSpec()] * 2, 6, torch.Generator().manual_seed(0))
    assert elu.act == "elu" and relu.act == "relu"
    x = torch.rand(3, 4, 84, 84, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        assert elu.forward(x).shape == (2, 3, 6)
    assert LearnerSpec(family="nature_cnn").n_params(0, 6) == 1_687_206  # the Nature CNN with 6 actions


def test_nature_cnn_learners_refused_on_cartpole():
    with pytest.raises(DistillhubError, match="nature_cnn"):
        dh.evaluate("cartpole-2d-k3", ["nature_cnn(act=relu,init=orthogonal)"], n_learners=2, n_episodes=1)


def test_optuna_suggest_follows_the_space():
    optuna = pytest.importorskip("optuna", reason="optuna is optional: pip install 'distillhub[nas]'")
    space = load_space("mlp")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # group=True is "experimental"
        sampler = optuna.samplers.TPESampler(seed=0, multivariate=True, group=True)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    seen = []
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study.optimize(lambda t: (seen.append(space.suggest(t)) or seen[-1].L * 1.0), n_trials=12)
    assert all(s in space for s in seen)
    for trial, spec in zip(study.trials, seen):
        assert ("h" in trial.params) == (spec.L > 0)  # width and activation only with a hidden layer


def test_space_as_a_distribution():
    dist = get_distribution("space:mlp")
    a = dist.sample(20, torch.Generator().manual_seed(0))
    assert a == dist.sample(20, torch.Generator().manual_seed(0)) and len({str(s) for s in a}) > 5
    assert all(s in load_space("mlp") for s in a)


# ------------------------------------------------------------------------------------- batched PPO
def test_a_policy_trained_in_a_batch_is_the_policy_trained_alone():
    """Bit for bit: parameters, scoring returns and training curves, whatever else is in the batch
    (other shapes, the same shape with other seeds, L = 0, a linear net)."""
    alone = train_policies(TASK, [(A, 3)], env_steps=TINY_STEPS, config=TINY, episodes=3, keep_params=True)[0]
    batch = train_policies(TASK, [(B, 1), (A, 5), (C, 3), (A, 3), (D, 0), (B, 3)], env_steps=TINY_STEPS, config=TINY,
                           episodes=3, keep_params=True)
    inside = batch[3]
    assert (inside.spec, inside.seed) == (A, 3)
    assert all(torch.equal(p, q) for p, q in zip(alone.params, inside.params))
    assert alone.returns == inside.returns and alone.score == inside.score
    np.testing.assert_array_equal(alone.train_returns, inside.train_returns)
    for r in batch:  # and every other member too
        solo = train_policies(TASK, [(r.spec, r.seed)], env_steps=TINY_STEPS, config=TINY, episodes=3, keep_params=True)[0]
        assert all(torch.equal(p, q) for p, q in zip(solo.params, r.params)), str(r.spec)
        assert solo.returns == r.returns


def test_batched_ppo_is_distillhubs_ppo():
    """The same algorithm and random draws as ``distillhub rl`` (PPORun): the same initial weights and
    states exactly, and after two PPO iterations the same weights up to float rounding (the critic's
    nn.Linear is addmm where the batch uses baddbmm, so the last bits differ)."""
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPOSettings

    cfg = PPOConfig(n_envs=4, n_steps=64, minibatch=96)
    mine = BatchedPPO(TASK, [(A, 3)], cfg)
    with tempfile.TemporaryDirectory() as tmp:
        ref = PPORun(PPOSettings(dims=2, n_envs=4, n_steps=64, minibatch=96, seed=3, learner=str(A)), tmp)
    assert all(torch.equal(p.detach(), q.detach()) for p, q in zip(ref.params, mine.groups[0].params))
    assert torch.equal(ref.obs, mine.obs[0])
    for _ in range(2):
        ref.epoch_step()
        mine.epoch_step()
    for p, q in zip(ref.params, mine.groups[0].params):
        torch.testing.assert_close(q.detach(), p.detach(), rtol=0, atol=1e-6)
        assert not torch.equal(p.detach(), ref.family.init(A, torch.Generator().manual_seed(3))[0])  # it trained
    critic = [mine.critic[0][0].T, mine.critic[1][0], mine.critic[2][0].T, mine.critic[3][0], mine.critic[4][0][:, :1].T,
              mine.critic[5][0][:1]]
    for p, q in zip(ref.critic.parameters(), critic):
        torch.testing.assert_close(q.detach(), p.detach(), rtol=0, atol=1e-6)
    assert torch.all(mine.critic[4][:, :, 1] == 0)  # the padding column of the value head stays zero


def test_ppo_learns_something():
    """A few dozen rollouts of the default algorithm lift alpha_c's return on 2-D cart-pole."""
    cfg = PPOConfig(n_envs=4, n_steps=128, minibatch=128, lr=1e-3)
    r = train_policies(TASK, [(LearnerSpec(), 0)], env_steps=30 * cfg.rollout_steps, config=cfg, episodes=10)[0]
    assert r.score > 2 * np.nanmean(r.train_returns[:2])
    assert r.env_steps == 30 * cfg.rollout_steps


def test_ppo_config_defaults_are_distillhub_rl_cartpole():
    from distillhub.distill.settings import PPOSettings

    ref = PPOSettings()
    assert all(getattr(ref, k) == v for k, v in PPOConfig().to_dict().items())


@pytest.mark.parametrize("kw", [{"n_envs": 0}, {"lr": -1.0}, {"gamma": 2.0}, {"minibatch": 1.5}, {"clip": float("nan")}])
def test_bad_ppo_settings(kw):
    with pytest.raises(InvalidSettingsError):
        PPOConfig(**kw)


class _NoTrainer(TaskFamily):
    """A registered family that can name its task but has no training environment (no ``train_env``)."""

    name = "toy-no-rl"

    def task_for_env(self, env_id):
        return TOY_TASK if env_id == TOY_TASK.env_id else None


TOY_TASK = Task(name="toy-no-rl", env_id="ToyNoRL-v0", obs_shape=(3,), n_actions=2, family="toy-no-rl")


@pytest.fixture
def no_trainer_family():
    from distillhub import tasks as registry

    register_family(_NoTrainer)
    try:
        yield TOY_TASK
    finally:
        registry._REGISTRY.pop(_NoTrainer.name)


def test_no_rl_trainer_for_a_family_without_a_training_environment(no_trainer_family):
    with pytest.raises(UnsupportedTaskError, match="no RL trainer"):
        ground_truth(no_trainer_family, [LearnerSpec()], seeds=1, env_steps=10)


ATARI_TINY = PPOConfig(n_envs=2, n_steps=16, minibatch=16, policy_epochs=1)


def test_an_atari_ground_truth_policy_trains_and_plays_its_own_game(isolated_cache):
    """Atari's ground truth is one ``distillhub rl atari`` run per policy: the settings name the dataset's game
    (not the settings' default, Pong), and the policy is scored in that game."""
    from distillhub.distill.ppmo import task_of
    from distillhub.families.atari import atari_task
    from distillhub.fidelity.ppo import ppo_settings, train_one

    task, spec = atari_task("Centipede"), LearnerSpec.parse("nature_cnn(act=tanh,init=xavier)")
    s = ppo_settings(task, spec, 1, env_steps=32, config=ATARI_TINY)
    assert (s.family, s.game, s.epochs, task_of(s).name) == ("atari", "Centipede", 1, "centipede")
    one = train_one(task, spec, 1, env_steps=32, config=ATARI_TINY, episodes=1)
    assert one.env_steps == 32 and len(one.returns) == 1
    assert one.score > 21  # a Centipede score: a Pong episode ends within -21..21
    gt = ground_truth(task, [spec], seeds=[1], env_steps=32, config=ATARI_TINY, episodes=1)
    assert gt["score"].tolist() == [one.score] and not gt["cached"].any()
    assert ground_truth(task, [spec], seeds=[1], env_steps=32, config=ATARI_TINY, episodes=1)["cached"].all()


MUJOCO_TINY = PPOConfig(n_envs=2, n_steps=50, minibatch=50, policy_epochs=1)


def test_a_mujoco_ground_truth_policy_is_the_policy_distillhub_rl_trains(isolated_cache, tmp_path):
    """MuJoCo has no batched trainer: each policy is one ``PPORun`` with ``distillhub rl mujoco``'s settings
    (MuJoCo's own clip and entropy coefficient where the study gives cart-pole's defaults), trained exactly as
    the command trains it, and cached like the batched ones."""
    import csv

    from distillhub.families.mujoco import mujoco_task
    from distillhub.fidelity.ppo import effective_config, ppo_settings, train_one

    task, spec = mujoco_task("Reacher"), LearnerSpec(L=1, h=16, act="tanh")
    cfg = effective_config(task, MUJOCO_TINY)
    assert (cfg.clip, cfg.ent_coef, cfg.n_envs) == (0.1, 0.0, 2)  # MuJoCo's defaults, the study's rollout size
    assert effective_config(TASK, TINY) == TINY  # cart-pole keeps what it is given (its cache keys unchanged)
    one = train_one(task, spec, 3, env_steps=200, config=MUJOCO_TINY, episodes=2)
    assert one.env_steps == 200 and len(one.returns) == 2 and one.score == pytest.approx(sum(one.returns) / 2)
    s = ppo_settings(task, spec, 3, env_steps=200, config=MUJOCO_TINY)
    out = tmp_path / "rl"
    proc = subprocess.run([sys.executable, "-m", "distillhub", "rl", "mujoco", "--env", "Reacher-v4", "--learner", str(spec),
                           "--seed", "3", "--epochs", str(s.epochs), "--n-envs", "2", "--n-steps", "50", "--minibatch", "50",
                           "--policy-epochs", "1", "--eval-every", "0", "--final-learners", "1", "--final-episodes", "1",
                           "--out", str(out), "--no-progress"], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "curves.csv") as f:
        curve = [float(r["train_return"]) for r in csv.DictReader(f)]
    np.testing.assert_allclose(one.train_returns, curve, rtol=1e-6)  # the same training, epoch by epoch
    gt = ground_truth(task, [spec, LearnerSpec(L=0)], seeds=[3], env_steps=200, config=MUJOCO_TINY, episodes=2)
    assert not gt["cached"].any() and gt.set_index("spec").loc[str(spec), "score"] == one.score
    assert ground_truth(task, [spec], seeds=[3], env_steps=200, config=MUJOCO_TINY, episodes=2)["cached"].all()
    assert len(list(cache_dir(task).glob("*.json"))) == 2


def test_a_mujoco_fidelity_study_runs_and_keeps_the_datasets_statistics(isolated_cache):
    res = run_fidelity("reacher-k64", n_archs=3, seeds=1, ppo_steps=200, gt_episodes=1, learners=2, episodes=1,
                       bootstrap=10, ppo=MUJOCO_TINY)
    assert len(res.archs) == 3 and res.protocol == "ppo-run-v1" and "ppo-run-v1" in res.notes()[0]
    assert res.ppo.clip == 0.1 and np.isfinite(res.archs[["one_step", "random_data", "gt_mean"]].to_numpy()).all()
    rnd = random_dataset(dh.load("reacher-k64"))
    assert torch.equal(rnd.extras["obs_mean"], dh.load("reacher-k64").extras["obs_mean"])


# ------------------------------------------------------------------------------------- ground truth cache
def test_ground_truth_is_cached_and_shared(isolated_cache):
    kw = {"seeds": 2, "env_steps": TINY_STEPS, "config": TINY, "episodes": 2}
    first = ground_truth(TASK, [A, C], **kw)
    assert len(first) == 4 and not first["cached"].any()
    files = sorted(cache_dir(TASK).glob("*.json"))
    assert len(files) == 4 and cache_dir(TASK).is_relative_to(isolated_cache)
    entry = json.loads(files[0].read_text())
    assert entry["key"]["task"] == "cartpole-2d" and entry["key"]["ppo"] == TINY.to_dict()
    again = ground_truth(TASK, [C, A, B], **kw)  # another study: A and C come from the cache
    assert again.set_index(["spec", "seed"]).loc[[(str(A), 0), (str(C), 1)], "cached"].all()
    assert not again[again["spec"] == str(B)]["cached"].any()
    merged = first.merge(again, on=["spec", "seed"])
    assert (merged["score_x"] == merged["score_y"]).all()
    other = ground_truth(TASK, [A], **{**kw, "config": PPOConfig(**{**TINY.to_dict(), "lr": 1e-3})})
    assert not other["cached"].any()  # other PPO settings: another key
    longer = ground_truth(TASK, [A], **{**kw, "env_steps": TINY_STEPS + 1})
    assert not longer["cached"].any() and (longer["env_steps"] == 3 * TINY.rollout_steps).all()


def test_ground_truth_in_worker_processes_matches(isolated_cache):
    kw = {"seeds": 2, "env_steps": TINY_STEPS, "config": TINY, "episodes": 2, "cache": False}
    one = ground_truth(TASK, [A, B, C], **kw, jobs=1, chunk=2)
    two = ground_truth(TASK, [A, B, C], **kw, jobs=2, chunk=2)
    assert (one["score"] == two["score"]).all() and (one["spec"] == two["spec"]).all()


@pytest.mark.parametrize("kw, match", [({"env_steps": 0}, "positive"), ({"seeds": []}, "seed"),
                                       ({"episodes": 0}, "episode")])
def test_ground_truth_bad_input(kw, match):
    with pytest.raises(InvalidSettingsError, match=match):
        ground_truth(TASK, [A], **{"seeds": 1, "env_steps": 10, **kw})


# ------------------------------------------------------------------------------------- metrics
def test_rank_metrics_known_values():
    t = np.arange(30, dtype=float) + 1
    perfect = rank_metrics(t * 2, t)
    assert all(math.isclose(perfect[k], 1.0) for k in ("spearman", "kendall", "spearman_top5", "spearman_top10",
                                                       "spearman_top20"))
    assert perfect["top1_pct_of_best"] == 100.0 and perfect["regret_at_1_pct"] == 0.0
    rev = rank_metrics(-t, t)
    assert math.isclose(rev["spearman"], -1.0) and math.isclose(rev["kendall"], -1.0)
    assert math.isclose(rev["top1_pct_of_best"], 100 / 30) and math.isclose(rev["regret_at_1_pct"], 100 - 100 / 30)
    few = rank_metrics(t[:8], t[:8])
    assert math.isnan(few["spearman_top10"]) and math.isnan(few["spearman_top20"])
    assert math.isclose(few["spearman_top5"], 1.0)
    from scipy import stats

    rng = np.random.default_rng(0)
    p, q = rng.integers(0, 5, 40).astype(float), rng.normal(size=40)  # ties in the proxy
    m = rank_metrics(p, q)
    assert math.isclose(m["kendall"], stats.kendalltau(p, q, variant="b").statistic)
    assert math.isclose(m["spearman"], stats.spearmanr(p, q).statistic)
    fav = q[p == p.max()].mean()
    assert math.isclose(m["top1_pct_of_best"], 100 * fav / q.max())  # ties for the favourite: their mean


def test_group_ranking_says_which_groups_the_proxy_over_and_under_rates():
    """Four architectures: the proxy ranks the two 0-layer nets top while RL ranks them bottom."""
    import pandas as pd

    from distillhub.fidelity.metrics import group_ranking

    archs = pd.DataFrame({"L": [0, 0, 2, 2], "h": [np.nan, np.nan, 16, 200], "act": ["", None, "tanh", "relu"],
                          "one_step": [400.0, 300.0, 200.0, 100.0], "gt_mean": [10.0, 20.0, 30.0, 40.0]})
    g = group_ranking(archs, fields=("L", "h", "act")).set_index(["field", "value"])
    # percentile ranks: proxy 1.0, 0.75, 0.5, 0.25; truth 0.25, 0.5, 0.75, 1.0
    assert g.loc[("L", "0"), "n"] == 2 and g.loc[("L", "0"), "rank_shift"] == pytest.approx(0.5)
    assert g.loc[("L", "2"), "rank_shift"] == pytest.approx(-0.5)
    assert g.loc[("L", "0"), "truth_mean"] == 15.0 and g.loc[("L", "0"), "proxy_mean"] == 350.0
    assert g.loc[("L", "0"), "spearman_within"] == pytest.approx(-1.0)
    assert set(g.loc["h"].index) == {"8-31", "128-512"} and set(g.loc["act"].index) == {"tanh", "relu"}  # L = 0 is its own row
    assert np.isnan(g.loc[("h", "8-31"), "spearman_within"])  # one architecture: no rho


def test_bootstrap_interval_and_noise_ceiling():
    rng = np.random.default_rng(1)
    truth = rng.normal(size=50)
    noisy = truth + 0.5 * rng.normal(size=50)
    stats = bootstrap_metrics(lambda i: rank_metrics(noisy[i], truth[i]), 50, n_resamples=300, seed=0)
    v, lo, hi = stats["spearman"]
    assert lo <= v <= hi and 0.5 < v < 1 and hi - lo < 0.4
    assert stats == bootstrap_metrics(lambda i: rank_metrics(noisy[i], truth[i]), 50, n_resamples=300, seed=0)
    assert seed_splits(3) == [((0,), (1, 2)), ((1,), (0, 2)), ((2,), (0, 1))] and seed_splits(1) == []
    assert len(seed_splits(4)) == 3  # {0,1}|{2,3}, {0,2}|{1,3}, {0,3}|{1,2}
    same = np.repeat(truth[:, None], 3, axis=1)
    assert math.isclose(noise_ceiling(same)(np.arange(50))["spearman"], 1.0)
    seeds = truth[:, None] + rng.normal(size=(50, 3))
    assert 0 < noise_ceiling(seeds)(np.arange(50))["spearman"] < 1
    assert all(math.isnan(v) for v in noise_ceiling(seeds[:, :1])(np.arange(50)).values())


# ------------------------------------------------------------------------------------- proxies
def test_proxies():
    ds = dh.load("cartpole-2d-k3")
    rnd = random_dataset(ds, seed=0)
    assert rnd.x.shape == ds.x.shape and rnd.y.shape == ds.y.shape and float(rnd.inner_lr) == float(ds.inner_lr)
    assert not torch.equal(rnd.x, ds.x) and torch.equal(random_dataset(ds, seed=0).x, rnd.x)
    specs = [LearnerSpec(L=1, h=8), LearnerSpec(L=1, h=64)]
    scores = one_step_scores(ds, specs, n_learners=3, n_episodes=2, seed=4)
    cell = dh.evaluate(ds, [str(specs[1])], n_learners=3, n_episodes=2, seed=4)
    assert math.isclose(scores[1], float(cell["mean"].iloc[0]))  # the evaluator's own cell
    relu = [synflow(LearnerSpec(L=2, h=h, act="relu"), TASK) for h in (8, 32, 128)]
    assert 0 < relu[0] < relu[1] < relu[2]  # wider nets carry more synaptic flow
    assert synflow(LearnerSpec(), TASK) == synflow(LearnerSpec(), TASK)


# ------------------------------------------------------------------------------------- the study
def test_run_fidelity_tiny_and_deterministic(tmp_path):
    res = run_fidelity("cartpole-2d-k3", ppo=TINY, **TINY_STUDY)
    assert len(res.archs) == 5 and {"one_step", "random_data", "n_params", "flops", "synflow", "gt_mean", "gt_seed0",
                                    "gt_seed1"} <= set(res.archs.columns)
    assert set(res.metrics["metric"]) == set(METRICS) and res.metrics["key"].nunique() == 11  # 10 proxies + ceiling
    table = res.table()
    assert table.index[0] == "one-step score" and "Spearman rho" in table.columns
    assert "Spearman rho" in res.summary()
    again = run_fidelity("cartpole-2d-k3", ppo=TINY, **TINY_STUDY)  # ground truth from the cache now
    assert again.metrics.drop(columns="seconds").equals(res.metrics.drop(columns="seconds"))
    assert again.archs.equals(res.archs)
    paths = res.write(tmp_path)
    assert sorted(p.name for p in paths) == ["fidelity-archs.csv", "fidelity-settings.json", "fidelity.csv",
                                             "fidelity.json", "fidelity.md", "fidelity.png"]
    assert "## Where the one-step score mis-ranks" in (tmp_path / "fidelity.md").read_text()
    groups = res.groups()
    assert set(groups["field"]) <= {"L", "h", "act", "init", "out_gain"} and groups.groupby("field")["n"].sum().le(5).all()
    saved = json.loads((tmp_path / "fidelity-settings.json").read_text())
    assert saved["settings"]["n_archs"] == 5 and saved["settings"]["ppo"]["n_envs"] == 2
    rows = json.loads((tmp_path / "fidelity.json").read_text())  # the shape `distillhub table` writes: the rows
    assert isinstance(rows, list) and {"dataset", "proxy", "metric", "value"} <= set(rows[0])
    from distillhub.plots import figure_pixels

    assert figure_pixels(res.figure()) == (800, 520)


@pytest.mark.parametrize("kw", [{"ppo_steps": 0}, {"n_archs": 2}, {"seeds": 0}, {"learners": 0}, {"bootstrap": -1}])
def test_bad_study_settings(kw):
    with pytest.raises(InvalidSettingsError):
        FidelitySettings(**kw)


def test_api_returns_dataframes():
    res = dh.fidelity("cartpole-2d-k3", ppo=TINY, **TINY_STUDY)
    import pandas as pd

    assert isinstance(res.metrics, pd.DataFrame) and isinstance(res.archs, pd.DataFrame)


# ------------------------------------------------------------------------------------- command and table
def test_cli_fidelity_tiny(tmp_path, capsys):
    assert main(["fidelity", "cartpole-2d-k3", "--out", str(tmp_path / "out"), *TINY_FLAGS]) == 0
    out = capsys.readouterr()
    assert "Spearman rho" in out.out and "noise ceiling" in out.out
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"fidelity.md", "fidelity.csv", "fidelity.json",
                                                              "fidelity-archs.csv", "fidelity-settings.json",
                                                              "fidelity.png"}


@pytest.mark.parametrize("args, match", [
    (["--space", "nope"], "unknown search space"),
    (["--space", "EMPTY"], "empty"),
    (["--space", "MALFORMED"], "range"),
    (["--ppo-steps", "0"], "ppo-steps"),
    (["--lr", "-1"], "--lr"),
])
def test_cli_bad_input_one_line_exit_2(args, match, tmp_path, capsys):
    (tmp_path / "empty.yaml").write_text("{}\n")
    (tmp_path / "bad.yaml").write_text("L: {low: 0}\n")
    args = [{"EMPTY": str(tmp_path / "empty.yaml"), "MALFORMED": str(tmp_path / "bad.yaml")}.get(a, a) for a in args]
    assert main(["fidelity", "cartpole-2d-k3", *args, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("distillhub fidelity: error:") and match in err


def test_cli_dataset_without_rl_trainer(tmp_path, capsys, no_trainer_family):
    from distillhub.dataset import Dataset

    ds = Dataset.from_tensors(torch.rand(3, 3), torch.randn(3, 2), 0.02, no_trainer_family, name="toy-k3",
                              provenance={"kind": "distilled", "algorithm": "ppmo"})
    ds.save(tmp_path / "toy")
    assert main(["fidelity", str(tmp_path / "toy"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "toy-no-rl" in err and "no RL trainer" in err


def test_an_atari_study_takes_the_cnn_space_and_refuses_the_mlp_one(tmp_path, capsys):
    from distillhub.dataset import Dataset
    from distillhub.families.atari import atari_task

    ds = Dataset.from_tensors(torch.rand(4, 4, 84, 84), torch.randn(4, 6), 0.02, atari_task("Pong", "gymnasium"),
                              name="pong-k4", provenance={"kind": "distilled", "algorithm": "ppmo"})
    ds.save(tmp_path / "pong")
    assert main(["fidelity", str(tmp_path / "pong"), "--space", "mlp", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nature-cnn" in err


def test_table_fidelity_kind(tmp_path, capsys):
    exp = yaml.safe_load((ROOT / "eval" / "fidelity.yaml").read_text())
    assert exp["kind"] == "fidelity" and exp["fidelity"]["n_archs"] == 200 and exp["fidelity"]["seeds"] == 3
    exp["fidelity"].update({**TINY_STUDY, "jobs": 1, "ppo": {"n_envs": 2, "n_steps": 32, "minibatch": 32, "policy_epochs": 2}})
    path = tmp_path / "fid.yaml"
    path.write_text(yaml.safe_dump(exp))
    assert main(["table", str(path), "--results-dir", str(tmp_path / "res"), "--no-progress"]) == 0
    names = {p.name for p in (tmp_path / "res").iterdir()}
    assert {"fid.md", "fid.csv", "fid.json", "fid-archs.csv", "fid-settings.json", "fid.png"} <= names
    assert isinstance(json.loads((tmp_path / "res" / "fid.json").read_text()), list)
    assert "Spearman rho" in (tmp_path / "res" / "fid.md").read_text()
    assert "## Where the one-step score mis-ranks" in (tmp_path / "res" / "fid.md").read_text()
    (tmp_path / "res" / "fid.png").unlink()
    assert main(["table", str(path), "--results-dir", str(tmp_path / "res"), "--plot-only"]) == 0
    assert (tmp_path / "res" / "fid.png").is_file()
    exp["fidelity"]["bogus"] = 1
    path.write_text(yaml.safe_dump(exp))
    capsys.readouterr()
    assert main(["table", str(path), "--results-dir", str(tmp_path / "res"), "--no-progress"]) == 2
    assert "bogus" in capsys.readouterr().err


# ------------------------------------------------------------------------------------- NAS example
def test_nas_optuna_example_runs_tiny(tmp_path):
    pytest.importorskip("optuna", reason="optuna is optional: pip install 'distillhub[nas]' (the test extra has it)")
    env = {**os.environ, "DISTILLHUB_CACHE": str(tmp_path / "cache"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "nas_optuna.py"), "--trials", "6", "--top", "2",
                           "--learners", "2", "--episodes", "2", "--ppo-steps", str(TINY_STEPS), "--seeds", "1",
                           "--gt-episodes", "2", "--n-envs", "2", "--n-steps", "32", "--minibatch", "32"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "TPE" in proc.stdout and "random" in proc.stdout and "RL return" in proc.stdout
