"""Training on a device (``--device``): refused in one line where there is none, bit for bit the same on
the CPU, checkpoints that move between devices; the GPU check script; CUDA-only tests skip on a CPU."""

from __future__ import annotations

import csv
import dataclasses
import os
import re
import subprocess
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from tests.clitools import ROOT, run_cli

try:
    from conftest import authors_mirror
except ImportError:  # run from the project root as a package
    from tests.conftest import authors_mirror

TINY = ["--dims", "1", "--n-steps", "16", "--n-envs", "4", "--minibatch", "32", "--eval-every", "4",
        "--eval-learners", "3", "--eval-episodes", "2", "--seed", "3", "--final-learners", "4", "--final-episodes", "2",
        "--no-progress"]
CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")


def _curves(path: Path) -> list[dict[str, str]]:
    with open(path) as f:  # wall-clock columns differ between runs; everything else must not
        return [{k: v for k, v in r.items() if k != "seconds" and not k.startswith("t_")} for r in csv.DictReader(f)]


def _tensors(obj):
    """Every tensor in nested dicts, lists and tuples."""
    if isinstance(obj, torch.Tensor):
        yield obj
    elif isinstance(obj, dict):
        for v in obj.values():
            yield from _tensors(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            yield from _tensors(v)


def _settings(**kw):
    from distillhub.distill.settings import PPMOSettings

    return PPMOSettings(family="cartpole", dims=1, k=2, meta_epochs=3, n_envs=4, n_steps=16, minibatch=32,
                        eval_every=0, final_learners=2, final_episodes=1, seed=3, **kw)


# ---------------------------------------------------------------------------------------- CPU
@NO_CUDA
@pytest.mark.parametrize("command", ["distill", "rl"])
def test_cuda_without_cuda_is_refused_in_one_line(command, tmp_path):
    out = tmp_path / "run"
    proc = run_cli(command, "cartpole", *TINY, "--device", "cuda", "--out", str(out), check=False)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(lines) == 1 and "cuda" in lines[0] and "no CUDA device" in lines[0], proc.stderr
    assert not out.exists()  # refused before anything ran


def test_unknown_device_is_refused():
    from distillhub.distill.ppmo import PPMORun
    from distillhub.errors import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match="unknown device"):
        PPMORun(_settings(device="tpu"), "unused")


def test_device_cpu_is_the_same_run_bit_for_bit(tmp_path):
    plain, cpu = tmp_path / "plain", tmp_path / "cpu"
    run_cli("distill", "cartpole", *TINY, "--meta-epochs", "4", "--out", str(plain))
    run_cli("distill", "cartpole", *TINY, "--meta-epochs", "4", "--device", "cpu", "--out", str(cpu))
    a, b = load_file(plain / "dataset/dataset.safetensors"), load_file(cpu / "dataset/dataset.safetensors")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert _curves(plain / "curves.csv") == _curves(cpu / "curves.csv")
    from distillhub.dataset import Dataset

    ra, rb = (Dataset.load(p / "dataset").card.meta["results"][-1] for p in (plain, cpu))
    assert ra["mean"] == rb["mean"] and ra["std"] == rb["std"]


def test_device_may_change_on_resume():
    from distillhub.distill.ppmo import check_resume_settings
    from distillhub.distill.settings import PPMOSettings, field_defaults

    mine = dataclasses.asdict(_settings(device="cpu"))
    check_resume_settings({**mine, "device": "cuda:1"}, mine, defaults=field_defaults(PPMOSettings))
    older = {k: v for k, v in mine.items() if k != "device"}  # a checkpoint from before --device
    check_resume_settings(older, {**mine, "device": "cuda"}, defaults=field_defaults(PPMOSettings))


def test_checkpoints_hold_cpu_tensors_and_settings_hold_the_device(tmp_path):
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.runlog import on_cpu

    run = PPMORun(_settings(device="auto"), tmp_path / "run")
    run.meta_epoch()
    run.checkpoint()
    state = torch.load(run.checkpoint_path, map_location="cpu", weights_only=True)
    assert state["settings"]["device"] == "auto"
    run.env.close()
    nested = {"a": [torch.ones(1), (torch.zeros(2), 3)], "b": "text"}
    assert on_cpu(nested)["a"][0] is nested["a"][0] and isinstance(on_cpu(nested)["a"][1], tuple)


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_gpu_check_tiny_on_the_cpu():
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    if authors_mirror() is not None:
        env["DISTILLHUB_MIRROR"] = str(authors_mirror())
    proc = subprocess.run(["bash", "benchmarks/gpu_check.sh", "--device", "cpu", "--tiny"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    out = proc.stdout
    rows = ("Table 1 cell: cartpole-2d-k3", "check: device cell vs CPU cell", "init + one-step training per learner",
            "PPMO meta-epoch: cartpole 2-D", "PPMO meta-epoch: Pong, encoder level 4",
            "PPMO meta-epoch: Centipede, full distillation", "3.73 s")
    for row in rows:
        assert row in out, out
    assert "play: 2 learners, float32" in out or re.search(r"Centipede play +\| skipped", out), out
    assert "correctness check passed" in out


# ---------------------------------------------------------------------------------------- CUDA
@CUDA
def test_ppmo_on_cuda_runs_checkpoints_and_resumes_on_the_cpu(tmp_path):
    from distillhub.distill.ppmo import PPMORun

    out = tmp_path / "run"
    run = PPMORun(_settings(device="cuda", meta_epochs=2), out)
    assert run.data.x.device.type == "cuda" and next(run.critic.parameters()).device.type == "cuda"
    run.run(progress=False)
    state = torch.load(out / "checkpoint.pt", weights_only=True)  # no map_location: CPU tensors throughout
    assert {t.device.type for t in _tensors(state)} == {"cpu"}
    again = PPMORun(_settings(device="cpu", meta_epochs=3), out)
    again.run(resume=True, progress=False)
    assert again.epoch == 3


@CUDA
def test_ppmo_on_cuda_agrees_with_the_cpu_to_rounding(tmp_path):
    from distillhub.distill.ppmo import PPMORun

    runs = [PPMORun(_settings(device=d, meta_epochs=1), tmp_path / d) for d in ("cpu", "cuda")]
    for r in runs:  # the same draws on both: only rounding differs (an action it flips would show here)
        r.meta_epoch()
        r.env.close()
    a, b = (r.data.tensors() for r in runs)
    for key in a:
        assert torch.allclose(a[key], b[key], rtol=1e-4, atol=1e-5), key


@CUDA
def test_ppo_and_atari_encoder_on_cuda(tmp_path):
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPOSettings

    ppo = PPORun(PPOSettings(family="cartpole", dims=1, epochs=2, n_envs=4, n_steps=16, minibatch=32, eval_every=0,
                             final_learners=2, final_episodes=1, device="cuda"), tmp_path / "ppo")
    assert ppo.run(progress=False)["n_learners"] == 2
    pytest.importorskip("ale_py")
    from distillhub.distill.settings import PPMOSettings

    s = PPMOSettings(family="atari", game="Pong", k=4, encoder_level=4, meta_epochs=1, n_envs=2, n_steps=8,
                     minibatch=8, eval_every=0, device="cuda")
    run = PPMORun(s, tmp_path / "pong")
    try:
        row = run.meta_epoch()
    finally:
        run.env.close()
    assert row["inner_lr"] > 0 and run.data.encoder["encoder.conv0.weight"].device.type == "cuda"


@CUDA
def test_batched_ppo_on_cuda_agrees_with_the_cpu():
    from distillhub.families.cartpole import cartpole_task
    from distillhub.fidelity.batched_ppo import train_policies
    from distillhub.fidelity.ppo import PPOConfig
    from distillhub.learners.spec import LearnerSpec

    members = [(LearnerSpec.parse("mlp(L=1,h=8)"), 0), (LearnerSpec.parse("mlp(L=2,h=16)"), 1)]
    cfg = PPOConfig(n_envs=2, n_steps=16, minibatch=16, policy_epochs=1)
    cpu, cuda = (train_policies(cartpole_task(1), members, env_steps=32, config=cfg, episodes=2, keep_params=True,
                                device=d) for d in ("cpu", "cuda"))
    for a, b in zip(cpu, cuda):
        assert all(torch.allclose(p, q, rtol=1e-4, atol=1e-5) for p, q in zip(a.params, b.params))
