"""PPMO and PPO through the real CLI with tiny budgets; exact resume after a kill."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from distillhub.dataset import Dataset

TINY = ["--dims", "1", "--n-steps", "16", "--n-envs", "4", "--minibatch", "32", "--eval-every", "4",
        "--eval-learners", "3", "--eval-episodes", "2", "--seed", "3"]


def _cli(*args, check=True, **kw):
    proc = subprocess.run([sys.executable, "-m", "distillhub", *args], capture_output=True, text=True, timeout=300,
                          check=False, **kw)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _curves(path: Path):
    with open(path) as f:
        # wall-clock columns (total seconds, per-phase t_*) differ between runs; everything else must not
        return [{k: v for k, v in r.items() if k != "seconds" and not k.startswith("t_")} for r in csv.DictReader(f)]


def kill_after_checkpoint(args, out, total: str, *, every: str = "2") -> None:
    """Start ``distillhub distill ARGS``, SIGKILL it once its first checkpoint exists (skip if it
    finished first)."""
    proc = subprocess.Popen([sys.executable, "-m", "distillhub", "distill", *args, "--meta-epochs", total,
                             "--checkpoint-every", every, "--out", str(out), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = out / "checkpoint.pt"
    deadline = time.time() + 180
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    state = torch.load(ckpt, weights_only=True)
    if state["epoch"] >= int(total):
        pytest.skip("the run finished before it could be killed")


def assert_resumes_exactly(args, tmp_path: Path, total: str, *, every: str = "2") -> None:
    """``distillhub distill ARGS`` run through, and run again killed after its first checkpoint and
    resumed: the same dataset tensors, bit for bit, and the same curves."""
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    _cli("distill", *args, "--meta-epochs", total, "--out", str(ref), "--no-progress")
    kill_after_checkpoint(args, killed, total, every=every)
    _cli("distill", *args, "--meta-epochs", total, "--out", str(killed), "--resume", "--no-progress")
    a, b = load_file(ref / "dataset/dataset.safetensors"), load_file(killed / "dataset/dataset.safetensors")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert _curves(ref / "curves.csv") == _curves(killed / "curves.csv")


def test_distill_writes_artifact_curves_plot_and_card(tmp_path):
    out = tmp_path / "run"
    _cli("distill", "cartpole", *TINY, "--meta-epochs", "8", "--out", str(out), "--no-progress")
    ds = Dataset.load(out / "dataset")
    assert ds.k == 2 and ds.task.name == "cartpole-1d"
    meta = ds.card.meta
    assert meta["provenance"]["algorithm"] == "ppmo" and meta["provenance"]["meta_epochs"] == 8
    assert meta["provenance"]["settings"]["n_steps"] == 16
    assert meta["results"][0]["n_learners"] == 100 and meta["results"][0]["distribution"] == "lambda"
    rows = _curves(out / "curves.csv")
    assert len(rows) == 8 and {"train_return", "pg_loss", "v_loss", "inner_lr"} <= set(rows[0])
    assert (out / "curves.png").stat().st_size > 1000
    # the learned inner lr moved from its initial 0.02
    assert float(ds.inner_lr) != pytest.approx(0.02)


def test_existing_run_folder_needs_resume(tmp_path):
    out = tmp_path / "run"
    _cli("distill", "cartpole", *TINY, "--meta-epochs", "2", "--out", str(out), "--no-progress")
    proc = _cli("distill", "cartpole", *TINY, "--meta-epochs", "2", "--out", str(out), "--no-progress", check=False)
    assert proc.returncode == 2 and "--resume" in proc.stderr and "Traceback" not in proc.stderr


def test_killed_run_resumes_to_the_same_result(tmp_path):
    total = "60"
    assert_resumes_exactly(["cartpole", *TINY], tmp_path, total, every="3")


def test_resume_with_other_settings_is_refused(tmp_path):
    out = tmp_path / "run"
    _cli("distill", "cartpole", *TINY, "--meta-epochs", "2", "--out", str(out), "--no-progress")
    proc = _cli("distill", "cartpole", *TINY[:-1], "4", "--meta-epochs", "4", "--out", str(out), "--resume",
                "--no-progress", check=False)
    assert proc.returncode == 2 and "seed" in proc.stderr


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_ppo_baseline_runs_and_checkpoints(tmp_path):
    out = tmp_path / "ppo"
    proc = _cli("rl", "cartpole", "--dims", "1", "--epochs", "3", "--n-steps", "16", "--eval-every", "0",
                "--out", str(out), "--no-progress")
    assert "PPO cartpole-1d after 3 epochs" in proc.stdout
    assert (out / "checkpoint.pt").exists() and len(_curves(out / "curves.csv")) == 3
    assert "stopped at" not in proc.stderr  # no time budget was given
    # a time budget that the epoch count cuts short is said, with how to go on
    proc = _cli("rl", "cartpole", "--dims", "1", "--epochs", "2", "--n-steps", "16", "--eval-every", "0",
                "--time-budget-s", "100000", "--out", str(tmp_path / "capped"), "--no-progress")
    assert "stopped at --epochs 2 with" in proc.stderr and "--resume and a larger --epochs" in proc.stderr


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_ppo_may_resume_with_another_eval_every_and_trains_the_same(tmp_path):
    """How often PPO scores its policy may change on --resume (a long run's evaluations cost more as the policy
    survives longer): the periodic score plays copies on its own generator, so the training is the same bits."""
    base = ["rl", "cartpole", "--dims", "1", "--n-steps", "16", "--n-envs", "2", "--minibatch", "16",
            "--eval-learners", "2", "--eval-episodes", "1", "--final-learners", "2", "--final-episodes", "1", "--no-progress"]
    ref, split = tmp_path / "ref", tmp_path / "split"
    _cli(*base, "--epochs", "6", "--eval-every", "1", "--out", str(ref))
    _cli(*base, "--epochs", "3", "--eval-every", "1", "--out", str(split))
    _cli(*base, "--epochs", "6", "--eval-every", "3", "--out", str(split), "--resume")
    a, b = _curves(ref / "curves.csv"), _curves(split / "curves.csv")
    drop = {"seconds", "eval_score"}
    assert [{k: v for k, v in r.items() if k not in drop} for r in a] == [{k: v for k, v in r.items() if k not in drop} for r in b]
    assert [bool(r.get("eval_score")) for r in b] == [True, True, True, False, False, True]
    first, second = (torch.load(p / "checkpoint.pt", weights_only=True)["params"] for p in (ref, split))
    assert all(torch.equal(x, y) for x, y in zip(first, second, strict=True))
    # the other evaluation settings stay fixed on resume
    proc = _cli("rl", "cartpole", "--dims", "1", "--n-steps", "16", "--n-envs", "2", "--minibatch", "16", "--epochs", "7",
                "--eval-learners", "3", "--eval-episodes", "1", "--final-learners", "2", "--final-episodes", "1",
                "--out", str(split), "--resume", "--no-progress", check=False)
    assert proc.returncode == 2 and "eval_learners" in proc.stderr


def test_checkpoint_from_before_a_setting_existed_resumes_at_its_default():
    """A setting added to distillhub after a checkpoint was written is compatible at its default (the
    behaviour the checkpoint was made with), and refused at any other value."""
    import dataclasses

    from distillhub.distill.ppmo import check_resume_settings
    from distillhub.distill.settings import PPMOSettings, field_defaults
    from distillhub.errors import DistillhubError

    mine = dataclasses.asdict(PPMOSettings(family="mujoco", env="Reacher-v4"))
    saved = {k: v for k, v in mine.items() if k != "reward_clip"}
    check_resume_settings(saved, mine, defaults=field_defaults(PPMOSettings))
    with pytest.raises(DistillhubError, match="reward_clip"):
        check_resume_settings(saved, {**mine, "reward_clip": 1.0}, defaults=field_defaults(PPMOSettings))
    with pytest.raises(DistillhubError, match="seed"):
        check_resume_settings({**saved, "seed": 5}, mine, defaults=field_defaults(PPMOSettings))


def test_the_labels_take_their_own_adam_rate(tmp_path):
    """``--label-lr``: Adam's first step moves each element by about its group's rate, so after one update
    every label moved by about label_lr while x and the inner lr moved by at most --lr."""
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings

    s = PPMOSettings(family="cartpole", dims=1, n_envs=4, n_steps=16, minibatch=64, policy_epochs=1, lr=1e-4,
                     label_lr=1e-2, seed=3)
    run = PPMORun(s, tmp_path)
    x0, y0, lr0 = (t.detach().clone() for t in (run.data.x, run.data.y, run.data.inner_lr))
    rates = sorted(g["lr"] for g in run.opt_data.param_groups)
    assert rates == [1e-4, 1e-2]
    run.meta_epoch()  # 64 transitions, one minibatch: one Adam step
    dy, dx = (run.data.y.detach() - y0).abs(), (run.data.x.detach() - x0).abs()
    assert 5e-3 < float(dy.max()) <= 1e-2 * 1.001 and float(dy.median()) > 1e-3
    assert float(dx.max()) <= 1e-4 * 1.001 and abs(float(run.data.inner_lr.detach() - lr0)) <= 1e-4 * 1.001
    plain = PPMORun(PPMOSettings(**{**s.__dict__, "label_lr": 0.0}), tmp_path / "plain")
    assert [len(g["params"]) for g in plain.opt_data.param_groups] == [len(list(plain.data.parameters()))]


def test_labels_may_start_at_zero_and_the_draws_after_them_stay_put(tmp_path):
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings
    from distillhub.errors import DistillhubError

    s = PPMOSettings(family="cartpole", dims=1, n_envs=4, n_steps=16, seed=3)
    normal, zeros = PPMORun(s, tmp_path / "n"), PPMORun(PPMOSettings(**{**s.__dict__, "y_init": "zeros"}), tmp_path / "z")
    assert not zeros.data.y.detach().any() and normal.data.y.detach().abs().sum() > 0
    assert torch.equal(normal.data.x.detach(), zeros.data.x.detach()) and torch.equal(normal.g.get_state(), zeros.g.get_state())
    with pytest.raises(DistillhubError, match="--y-init must be"):
        PPMORun(PPMOSettings(**{**s.__dict__, "y_init": "ones"}), tmp_path / "bad")


def test_run_json_names_only_the_family_settings_and_every_session_is_recorded(tmp_path):
    """run.json's settings leave out what cart-pole ignores (no Atari `game`, no MuJoCo `env`), and
    sessions.json records the code version at the start and at each --resume (issue 33)."""
    import json

    out = tmp_path / "run"
    _cli("distill", "cartpole", *TINY, "--meta-epochs", "2", "--out", str(out), "--no-progress")
    _cli("distill", "cartpole", *TINY, "--meta-epochs", "4", "--out", str(out), "--resume", "--no-progress")
    summary = json.loads((out / "run.json").read_text())
    settings = summary["settings"]
    assert settings["family"] == "cartpole" and settings["dims"] == 1
    assert not {"game", "env", "encoder_level"} & set(settings)
    sessions = json.loads((out / "sessions.json").read_text())
    assert [s["event"] for s in sessions] == ["start", "resume"] and sessions[1]["epoch"] == 2
    assert all(s["code_version"].startswith(summary["code_version"].split()[0]) for s in sessions)
    assert summary["sessions"] == sessions
