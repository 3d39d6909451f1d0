"""Every implementation satisfies its named contract (:mod:`distillhub.envs.protocols`, :mod:`distillhub.learners.protocols`, :mod:`distillhub.distill.protocols`): the batched evaluation
envs, the training envs, the learner batches and the runs. ``isinstance`` checks the members exist (and
``run_episodes`` no longer probes for them); :func:`_static` lets a type checker hold the signatures."""

from __future__ import annotations

import subprocess
import sys
from typing import TYPE_CHECKING

import pytest
import torch

from distillhub.distill.ppmo import PPMORun
from distillhub.distill.ppo import PPORun
from distillhub.distill.protocols import Run, RunSettings
from distillhub.distill.settings import PPMOSettings, PPOSettings
from distillhub.envs.cartpole import BatchedNDCartPole
from distillhub.envs.protocols import BatchedEnv, EnvPart, PipelinedEnv, TrainEnv
from distillhub.envs.training import CartPoleTrainEnv
from distillhub.envs.vector import EpisodeBatch, VectorEpisodes
from distillhub.families.gym import GymEpisodes, GymTrainEnv
from distillhub.learners.protocols import Learners
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import LearnerBatch
from distillhub.tasks import parse_task, task_for_env

if TYPE_CHECKING:
    from distillhub.envs.atari import BatchedAtari, EmulatorPart
    from distillhub.envs.mujoco import BatchedMuJoCo
    from distillhub.envs.training import AtariTrainEnv, MuJoCoTrainEnv
    from distillhub.learners.cnn import CNNBatch


def _static(cartpole: BatchedNDCartPole, atari: BatchedAtari, mujoco: BatchedMuJoCo, part: EmulatorPart,
            train: tuple[CartPoleTrainEnv, MuJoCoTrainEnv, AtariTrainEnv, GymTrainEnv],
            learners: tuple[LearnerBatch, CNNBatch], runs: tuple[PPMORun, PPORun]) -> None:
    """Never called: for a type checker (``mypy tests/test_protocols.py``), each assignment holds an
    implementation to its protocol's signatures."""
    envs: list[BatchedEnv] = [cartpole, atari, mujoco]
    pipelined: PipelinedEnv = atari
    parts: EnvPart = part
    trains: list[TrainEnv] = list(train)
    batches: list[Learners] = list(learners)
    run: list[Run] = list(runs)
    del envs, pipelined, parts, trains, batches, run


def test_the_cartpole_batch_is_an_episode_batch_that_reorders():
    env = BatchedNDCartPole(2, (3, 4))
    assert isinstance(env, EpisodeBatch) and isinstance(env, BatchedEnv) and not isinstance(env, PipelinedEnv)
    assert env.supports_reorder and env.parts == () and env.batch_shape == (3, 4) and env.n_envs == 12
    env.close()  # nothing to release, but there to call


def test_the_gym_batch_is_a_vector_batch_that_does_not_reorder():
    env = GymEpisodes(task_for_env("Acrobot-v1"), (2, 2))
    try:
        assert isinstance(env, VectorEpisodes) and isinstance(env, BatchedEnv) and not env.supports_reorder
        with pytest.raises(NotImplementedError, match="cannot permute"):
            env.reorder(torch.zeros(2, 2, dtype=torch.long))
    finally:
        env.close()


def test_mujoco_batch_and_training_env():
    pytest.importorskip("mujoco")
    from distillhub.envs.mujoco import BatchedMuJoCo, RunningNorm
    from distillhub.envs.training import MuJoCoTrainEnv

    env = BatchedMuJoCo("Reacher-v4", (1, 2), norm=RunningNorm(10))
    train = MuJoCoTrainEnv("Reacher-v4", 2)
    try:
        assert isinstance(env, BatchedEnv) and env.parts == () and not env.supports_reorder
        assert isinstance(train, TrainEnv) and isinstance(train.norm, RunningNorm)
    finally:
        env.close()
        train.close()


def test_atari_batch_is_pipelined_and_its_parts_are_env_parts():
    pytest.importorskip("ale_py")
    pytest.importorskip("cv2")
    from distillhub.envs.atari import BatchedAtari
    from distillhub.envs.training import AtariTrainEnv

    env = BatchedAtari("Pong", (2, 1), max_steps=10)
    train = AtariTrainEnv("Pong", 1)
    try:
        assert isinstance(env, PipelinedEnv) and len(env.parts) == 2
        assert all(isinstance(p, EnvPart) for p in env.parts)
        assert isinstance(train, TrainEnv) and train.norm is None
    finally:
        env.close()
        train.close()


def test_training_envs_without_a_normaliser_say_none():
    for env in (CartPoleTrainEnv(2, 2), GymTrainEnv(task_for_env("Acrobot-v1"), 2)):
        try:
            assert isinstance(env, TrainEnv) and env.norm is None
        finally:
            env.close()


def test_learner_batches():
    g = torch.Generator().manual_seed(0)
    mlp = LearnerBatch.init([LearnerSpec.parse("mlp(h=8,L=1)"), LearnerSpec.parse("mlp(h=4,L=2)")], 8, 4, g)
    assert isinstance(mlp, Learners) and mlp.device == torch.device("cpu")
    assert mlp.cast(torch.float32) is mlp
    with pytest.raises(ValueError, match="float32"):
        mlp.cast(torch.bfloat16)
    from distillhub.learners.cnn import CNNBatch

    cnn = CNNBatch.init([LearnerSpec.parse("nature_cnn()")], 3, g, level=4)  # the last layer alone: small
    assert isinstance(cnn, Learners) and cnn.device == torch.device("cpu")


def test_runs(tmp_path):
    task = parse_task("cartpole-2d")
    assert task.family == "cartpole"
    ppmo = PPMORun(PPMOSettings(family="cartpole", dims=2, k=3, n_envs=2), tmp_path / "ppmo")
    ppo = PPORun(PPOSettings(family="cartpole", dims=2, n_envs=2), tmp_path / "ppo")
    for run in (ppmo, ppo):
        try:
            assert isinstance(run, Run) and isinstance(run.s, RunSettings) and isinstance(run.env, TrainEnv)
        finally:
            run.env.close()


def test_the_protocols_import_no_torch():
    code = "import sys, distillhub.envs.protocols, distillhub.learners.protocols, distillhub.distill.protocols; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
