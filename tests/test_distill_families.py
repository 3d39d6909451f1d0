"""PPMO and PPO on MuJoCo and Atari through the real CLI with tiny budgets; exact resume after a kill."""

import pytest
import torch

from distillhub.dataset import Dataset
from tests.test_distill import _cli, _curves, assert_resumes_exactly

MUJOCO = ["mujoco", "--env", "Reacher-v4", "--k", "8", "--n-envs", "3", "--n-steps", "20", "--minibatch", "30",
          "--eval-every", "3", "--eval-learners", "2", "--eval-episodes", "1", "--final-learners", "2",
          "--final-episodes", "1", "--seed", "1"]
ATARI = ["atari", "--game", "pong", "--k", "4", "--encoder-level", "4", "--n-envs", "2", "--n-steps", "8",
         "--minibatch", "8", "--eval-every", "3", "--eval-learners", "1", "--eval-episodes", "1", "--eval-max-steps", "20",
         "--final-learners", "1", "--final-episodes", "1", "--seed", "1"]


@pytest.mark.parametrize("args,total", [(MUJOCO, "9"), pytest.param(ATARI, "6", marks=pytest.mark.slow)],  # Atari ~35 s
                         ids=["mujoco", "atari"])
def test_killed_run_resumes_exactly(tmp_path, args, total):
    assert_resumes_exactly(args, tmp_path, total)


def test_mujoco_artifact_ships_log_std_and_frozen_normaliser(tmp_path):
    out = tmp_path / "run"
    _cli("distill", *MUJOCO, "--meta-epochs", "6", "--out", str(out), "--no-progress")
    ds = Dataset.load(out / "dataset")
    assert ds.task.env_id == "Reacher-v4" and ds.k == 8 and tuple(ds.y.shape) == (8, 2)
    assert tuple(ds.extras["y_logstd"].shape) == (1, 2) and tuple(ds.extras["obs_mean"].shape) == (11,)
    # the statistics are the running normaliser's, not the identity it started from
    assert not torch.allclose(ds.extras["obs_mean"], torch.zeros(11)) and (ds.extras["obs_var"] > 0).all()
    assert ds.card.meta["observation_normalisation"]["clip"] == 10.0
    assert ds.card.meta["provenance"]["settings"]["clip"] == 0.1  # the authors' MuJoCo clip
    rows = _curves(out / "curves.csv")
    assert len(rows) == 6 and "log_std" in rows[0]
    # evaluating it uses the dataset's own statistics
    proc = _cli("eval", str(out / "dataset"), "--agents", "2", "--episodes", "1")
    assert "frozen obs_mean/obs_var" in proc.stdout + proc.stderr


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_atari_ladder_starts_from_the_level_above(tmp_path):
    l4, l3 = tmp_path / "l4", tmp_path / "l3"
    _cli("distill", *ATARI, "--meta-epochs", "2", "--out", str(l4), "--no-progress")
    src = Dataset.load(l4 / "dataset")
    assert src.card.meta["encoder"]["level"] == 4
    assert {k for k in src.extras} == {f"encoder.{n}.{p}" for n in ("conv0", "conv1", "conv2", "fc0") for p in ("weight", "bias")}
    i = ATARI.index("--encoder-level")
    lower = [*ATARI[: i + 1], "3", *ATARI[i + 2 :]]
    _cli("distill", *lower, "--init-from", str(l4), "--meta-epochs", "0", "--out", str(l3), "--no-progress")
    ds = Dataset.load(l3 / "dataset")
    assert ds.card.meta["encoder"]["level"] == 3 and "encoder.fc0.weight" not in ds.extras
    assert torch.equal(ds.x, src.x) and torch.equal(ds.y, src.y)
    for key in ds.extras:
        assert torch.equal(ds.extras[key], src.extras[key]), key
    assert ds.card.meta["provenance"]["initialised_from"] == str(l4)
    # a level-4 run cannot start from a level-3 encoder
    proc = _cli("distill", *ATARI, "--init-from", str(l3), "--meta-epochs", "1", "--out", str(tmp_path / "bad"),
                "--no-progress", check=False)
    assert proc.returncode == 2 and "needs at least 4" in proc.stderr and "top of the ladder" in proc.stderr


@pytest.mark.parametrize("args", [["mujoco", "--env", "Reacher-v4"], ["atari", "--game", "pong", "--eval-max-steps", "10"]],
                         ids=["mujoco", "atari"])
def test_ppo_baseline_on_other_families(tmp_path, args):
    out = tmp_path / "ppo"
    proc = _cli("rl", *args, "--epochs", "2", "--n-envs", "2", "--n-steps", "16", "--minibatch", "16", "--eval-every", "0",
                "--final-learners", "2", "--final-episodes", "1", "--out", str(out), "--no-progress")
    assert "after 2 epochs" in proc.stdout and len(_curves(out / "curves.csv")) == 2


def test_cartpole_starts_from_a_dataset_of_the_same_task_only(tmp_path):
    """`--init-from` on cart-pole (fine-tuning a dataset for another learner distribution): x, y and the inner lr
    are the source's (named as `distillhub eval` names it); a dataset of another number of dimensions is
    refused in one line, and so is a name that is no dataset."""
    from distillhub.registry import load_dataset

    src = load_dataset("cartpole-2d-k3")
    out = tmp_path / "space"
    base = ["distill", "cartpole", "--dims", "2", "--k", "3", "--init-from", "cartpole-2d-k3", "--final-learners", "2",
            "--final-episodes", "1", "--no-progress"]
    _cli(*base, "--distribution", "space:mlp", "--meta-epochs", "0", "--out", str(out))
    ds = Dataset.load(out / "dataset")
    assert torch.equal(ds.x, src.x) and torch.equal(ds.y, src.y) and torch.equal(ds.inner_lr, src.inner_lr)
    assert ds.card.meta["learner"]["distribution"] == "space:mlp"
    proc = _cli("distill", "cartpole", "--dims", "5", "--k", "3", "--init-from", str(src.path), "--meta-epochs", "1",
                "--out", str(tmp_path / "bad"), "--no-progress", check=False)
    assert proc.returncode == 2 and "is a dataset for cartpole-2d" in proc.stderr and "not cartpole-5d" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = _cli(*base, "--meta-epochs", "0", "--init-from", "cartpole-2d-k33", "--out", str(tmp_path / "typo"), check=False)
    assert proc.returncode == 2 and "cartpole-2d-k33" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_mujoco_init_from_continues_the_sources_observation_normaliser(tmp_path):
    """Issue 34 (continuing Hopper and HalfCheetah with `--init-from`): a MuJoCo dataset's x are in the units of its
    frozen observation statistics, so the new run's running normaliser starts from them (counted as
    INIT_NORM_COUNT observations), not from a fresh one that the first rollout would pull to the reset states."""
    from distillhub.distill.ppmo import INIT_NORM_COUNT
    from distillhub.registry import load_dataset

    src = load_dataset("reacher-k64")
    out = tmp_path / "more"
    _cli("distill", "mujoco", "--env", "Reacher-v4", "--k", "64", "--init-from", "reacher-k64", "--meta-epochs", "0",
         "--final-learners", "2", "--final-episodes", "1", "--out", str(out), "--no-progress")
    ds = Dataset.load(out / "dataset")
    assert torch.equal(ds.x, src.x) and torch.equal(ds.inner_lr, src.inner_lr)
    # only the reset observations (10 of them against 1e6) were added to the source's statistics
    assert INIT_NORM_COUNT == 1e6
    torch.testing.assert_close(ds.extras["obs_mean"], src.extras["obs_mean"], atol=1e-4, rtol=0)
    torch.testing.assert_close(ds.extras["obs_var"], src.extras["obs_var"], atol=1e-4, rtol=1e-4)
    fresh = tmp_path / "fresh"
    _cli("distill", "mujoco", "--env", "Reacher-v4", "--k", "64", "--meta-epochs", "0", "--final-learners", "2",
         "--final-episodes", "1", "--out", str(fresh), "--no-progress")
    assert (Dataset.load(fresh / "dataset").extras["obs_var"] - src.extras["obs_var"]).abs().max() > 1e-2
