"""The mjbatch stepper against gymnasium, step for step and bit for bit, on every environment it supports."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from distillhub.envs.mjbatch import RULES, MjVectorEnv, choose_backend
from distillhub.envs.mujoco import BatchedMuJoCo, RunningNorm
from distillhub.envs.training import MuJoCoTrainEnv
from distillhub.errors import DistillhubError

pytest.importorskip("mujoco")
gym = pytest.importorskip("gymnasium")

ENVS = sorted(RULES)


def _actions(rng: np.random.Generator, low: np.ndarray, high: np.ndarray, n: int) -> np.ndarray:
    """Uniform a little beyond the bounds (MuJoCo clamps the controls; both sides must agree on that too)."""
    span = high - low
    return rng.uniform(low - 0.2 * span, high + 0.2 * span, size=(n, len(low)))


@pytest.mark.parametrize("env_id", ENVS)
def test_vector_env_matches_gymnasium(env_id):
    """``MjVectorEnv`` vs ``gym.make_vec``: float32 actions, episodes that end (terminated, and truncated at a
    short step limit) and restart on the next step; a second seeded reset half way."""
    n, limit = 6, 40
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=limit)
    mine = MjVectorEnv(env_id, n, max_episode_steps=limit)
    rng = np.random.default_rng(1)
    low, high = ref.single_action_space.low, ref.single_action_space.high
    ends = 0
    try:
        for seed in (7, 12345):
            obs_ref, _ = ref.reset(seed=seed)
            obs, _ = mine.reset(seed=seed)
            assert np.array_equal(obs, obs_ref) and obs.dtype == obs_ref.dtype
            for t in range(150):
                a = _actions(rng, low, high, n).astype(np.float32)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    want = ref.step(a)[:4]
                got = mine.step(a)[:4]
                for name, x, y in zip(("obs", "reward", "terminated", "truncated"), got, want):
                    assert x.dtype == y.dtype and np.array_equal(x, y), f"{env_id} step {t}: {name} differs"
                ends += int((want[2] | want[3]).sum())
    finally:
        ref.close()
    assert ends >= n  # episodes did end and restart


@pytest.mark.parametrize("env_id", ENVS)
def test_train_env_matches_gymnasium(env_id):
    """``MuJoCoTrainEnv`` on both backends: float64 actions, seeded resets of the ended slots, the running
    normaliser, and a checkpoint taken on one backend and resumed on the other."""
    n = 4
    envs = {b: MuJoCoTrainEnv(env_id, n, backend=b) for b in ("gymnasium", "mjbatch")}
    assert envs["mjbatch"].backend == "mjbatch"
    gens = {b: torch.Generator().manual_seed(3) for b in envs}
    rng = np.random.default_rng(2)
    low, high = envs["mjbatch"].low, envs["mjbatch"].high
    try:
        obs = {b: e.reset(gens[b]) for b, e in envs.items()}
        assert torch.equal(obs["gymnasium"], obs["mjbatch"])
        for t in range(120):
            a = torch.from_numpy(_actions(rng, low, high, n))
            out = {b: e.step(a) for b, e in envs.items()}
            for x, y in zip(out["gymnasium"], out["mjbatch"]):
                assert x.dtype == y.dtype and torch.equal(x, y), f"{env_id} step {t}"
            done = out["gymnasium"][2] | out["gymnasium"][3]
            done[t % n] |= t % 37 == 0  # also restart some that did not end
            obs = {b: e.reset_done(done, gens[b]) for b, e in envs.items()}
            assert torch.equal(obs["gymnasium"], obs["mjbatch"])
            if t == 60:  # swap the states: each backend resumes the other's checkpoint
                states = {b: e.get_state() for b, e in envs.items()}
                envs["gymnasium"].set_state(states["mjbatch"])
                envs["mjbatch"].set_state(states["gymnasium"])
        assert torch.equal(envs["gymnasium"].norm.mean, envs["mjbatch"].norm.mean)
    finally:
        for e in envs.values():
            e.close()


def test_batched_mujoco_scores_match_gymnasium():
    """BatchedMuJoCo on both backends: the same observations while a running normaliser reads every slot,
    and the same rewards and ends for the slots still playing once the statistics are frozen (the mjbatch
    backend then stops stepping finished slots)."""
    for frozen in (False, True):
        envs = [BatchedMuJoCo("Hopper-v4", (2, 3), norm=RunningNorm(11, frozen=frozen), backend=b, max_steps=80)
                for b in ("gymnasium", "mjbatch")]
        gens = [torch.Generator().manual_seed(5) for _ in envs]
        try:
            obs = [e.reset(g) for e, g in zip(envs, gens)]
            assert torch.equal(*obs)
            for _ in range(90):
                a = torch.randn((2, 3, 3), generator=gens[0])
                (o1, r1, te1, tr1), (o2, r2, te2, tr2) = (e.step(a) for e in envs)
                assert torch.equal(r1, r2) and torch.equal(te1, te2) and torch.equal(tr1, tr2)
                running = ~envs[0].done
                assert torch.equal(o1[running], o2[running]) if frozen else torch.equal(o1, o2)
            assert envs[0].done.all() and torch.equal(envs[0].done, envs[1].done)
        finally:
            for e in envs:
                e.close()


def test_backend_choice(monkeypatch):
    assert choose_backend("Hopper-v4") == "mjbatch"
    assert choose_backend("Ant-v4") == "gymnasium" and choose_backend("Hopper-v5") == "gymnasium"
    assert choose_backend("Hopper-v4", "gymnasium") == "gymnasium"
    monkeypatch.setenv("DISTILLHUB_MUJOCO_BACKEND", "gymnasium")
    assert choose_backend("Hopper-v4") == "gymnasium"
    with pytest.raises(DistillhubError, match="reproduces"):
        choose_backend("Ant-v4", "mjbatch")
    with pytest.raises(DistillhubError, match="must be one of"):
        choose_backend("Hopper-v4", "fast")
