"""N-D cart-pole (SPEC section 2): the gymnasium env, its equivalence with CartPole-v1, and the
batched torch implementation checked step for step against it."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from distillhub.envs import ENV_ID
from distillhub.envs.cartpole import BatchedNDCartPole, NDCartPoleEnv

DIMS = [1, 2, 3, 4, 5]


def make(dims: int) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(ENV_ID, dims=dims)


def balance(obs: np.ndarray, dims: int) -> int:
    """A simple controller that keeps every pole up for 500 steps: push the most urgent axis
    toward where its pole is falling."""
    s = np.asarray(obs, dtype=np.float64).reshape(dims, 4)
    u = s[:, 2] + 0.5 * s[:, 3] + 0.01 * s[:, 0] + 0.05 * s[:, 1]
    i = int(np.argmax(np.abs(u)))
    return 2 * i + int(u[i] > 0)


# ---------------------------------------------------------------- gymnasium environment


@pytest.mark.parametrize("dims", DIMS)
def test_env_checker_passes(dims):
    env = make(dims)
    assert isinstance(env.unwrapped, NDCartPoleEnv)
    assert env.observation_space.shape == (4 * dims,)
    assert env.action_space.n == 2 * dims
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)


def _run_pair(ref: gym.Env, ours: gym.Env, seed: int, policy) -> int:
    """Step both envs with the same actions; compare obs (exactly), rewards and flags."""
    o_ref, _ = ref.reset(seed=seed)
    o_ours, _ = ours.reset(seed=seed)
    assert o_ours.dtype == o_ref.dtype == np.float32
    np.testing.assert_array_equal(o_ours, o_ref)
    steps = 0
    while True:
        a = policy(o_ref)
        r_ref = ref.step(a)
        r_ours = ours.step(a)
        steps += 1
        assert r_ours[0].dtype == np.float32
        np.testing.assert_array_equal(r_ours[0], r_ref[0], err_msg=f"seed {seed} step {steps}")
        assert r_ours[1] == r_ref[1] == 1.0
        assert (bool(r_ours[2]), bool(r_ours[3])) == (bool(r_ref[2]), bool(r_ref[3])), f"seed {seed} step {steps}"
        o_ref = r_ref[0]
        if r_ref[2] or r_ref[3]:
            return steps


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 7, 123])
def test_1d_matches_gymnasium_cartpole_v1_random_actions(seed):
    ref, ours = make_cartpole_v1(), make(1)
    rng = np.random.default_rng(seed)
    steps = _run_pair(ref, ours, seed, lambda obs: int(rng.integers(2)))
    assert steps < 500  # random actions fail: the failing step (reward 1, terminated) was compared


@pytest.mark.parametrize("seed", [3, 11])
def test_1d_matches_gymnasium_cartpole_v1_exactly_until_truncation(seed):
    ref, ours = make_cartpole_v1(), make(1)
    steps = _run_pair(ref, ours, seed, lambda obs: balance(obs, 1))
    assert steps == 500


def make_cartpole_v1() -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make("CartPole-v1")


def test_reward_counts_failing_step_and_episode_ends_at_500():
    env = make(2)
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:  # always push axis 0 right: fails quickly
        _, r, term, trunc, _ = env.step(1)
        total += r
        steps += 1
        if term or trunc:
            break
    assert term and not trunc and total == steps
    obs, _ = env.reset(seed=1)
    total = 0.0
    while True:
        obs, r, term, trunc, _ = env.step(balance(obs, 2))
        total += r
        if term or trunc:
            break
    assert trunc and not term and total == 500.0


@pytest.mark.parametrize("dims", [1, 3])
def test_reset_bounds(dims):
    env = make(dims)
    states = np.stack([env.reset(seed=s)[0] for s in range(200)])
    assert states.shape == (200, 4 * dims)
    assert np.all(np.abs(states) <= 0.05)
    assert states.min() < -0.045 and states.max() > 0.045  # uniform over the whole interval
    benv = BatchedNDCartPole(dims, 500)
    obs = benv.reset(torch.Generator().manual_seed(0))
    assert obs.shape == (500, 4 * dims) and obs.dtype == torch.float32
    assert torch.all(benv.state.abs() <= 0.05)
    assert benv.state.min() < -0.049 and benv.state.max() > 0.049
    assert abs(float(benv.state.mean())) < 0.005
    assert not benv.done.any() and (benv.steps == 0).all()


# ---------------------------------------------------------------- action mapping


@pytest.mark.parametrize("dims", [1, 2, 3])
def test_action_mapping_from_rest(dims):
    """From the upright rest state only the pushed axis moves: +F for odd actions, -F for even."""
    for a in range(2 * dims):
        env = make(dims).unwrapped
        env.reset(seed=0)
        env.state = np.zeros(4 * dims)
        obs, *_ = env.step(a)
        s = obs.reshape(dims, 4)
        axis, sign = a // 2, (1.0 if a % 2 == 1 else -1.0)
        assert np.sign(s[axis, 1]) == sign, f"action {a}: x_dot of axis {axis} should have sign {sign}"
        assert np.sign(s[axis, 3]) == -sign  # the pole tips the other way
        others = np.delete(s, axis, axis=0)
        assert np.all(others == 0.0), f"action {a} moved axes other than {axis}"

        benv = BatchedNDCartPole(dims, 1)
        benv.set_state(torch.zeros(1, 4 * dims, dtype=torch.float64))
        bobs, *_ = benv.step(torch.tensor([a]))
        np.testing.assert_allclose(bobs[0].numpy(), obs, rtol=0, atol=1e-7)


def test_unpushed_axes_feel_only_gravity():
    """An axis that is not pushed evolves as with zero force, whichever other axis is pushed."""
    dims = 3
    start = np.random.default_rng(0).uniform(-0.05, 0.05, 4 * dims)
    results = {}
    for a in range(2 * dims):
        env = make(dims).unwrapped
        env.reset(seed=0)
        env.state = start.copy()
        env.step(a)
        results[a] = env.state.reshape(dims, 4).copy()
    for axis in range(dims):
        untouched = [results[a][axis] for a in results if a // 2 != axis]
        for row in untouched[1:]:
            np.testing.assert_array_equal(row, untouched[0])
        plus, minus = results[2 * axis + 1][axis], results[2 * axis][axis]
        assert plus[1] > untouched[0][1] > minus[1]  # x_dot: +F > no force > -F
        # zero force on an untouched axis: x advances by tau * x_dot and theta by tau * theta_dot
        np.testing.assert_allclose(untouched[0][0], start[4 * axis] + 0.02 * start[4 * axis + 1], rtol=0, atol=1e-15)


def test_invalid_action_and_dims_rejected():
    env = make(2).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(4)
    with pytest.raises(ValueError):
        NDCartPoleEnv(dims=0)


# ---------------------------------------------------------------- batched torch implementation


@pytest.mark.parametrize("dims", DIMS)
def test_batched_matches_gym_step_for_step(dims):
    """Episodes 0-1 act randomly (terminate), 2-3 balance (reach the 500-step truncation)."""
    n = 4
    envs = [make(dims) for _ in range(n)]
    obs = [env.reset(seed=100 * dims + i)[0] for i, env in enumerate(envs)]
    benv = BatchedNDCartPole(dims, n)
    benv.set_state(torch.tensor(np.stack([env.unwrapped.state for env in envs])))
    np.testing.assert_array_equal(benv.observation().numpy(), np.stack(obs))
    rng = np.random.default_rng(dims)
    alive = [True] * n
    lengths = [0] * n
    ended = [None] * n
    for t in range(510):
        actions = [int(rng.integers(2 * dims)) if i < 2 else balance(obs[i], dims) for i in range(n)]
        bobs, brew, bterm, btrunc = benv.step(torch.tensor(actions))
        for i, env in enumerate(envs):
            if not alive[i]:
                assert brew[i] == 0.0 and not bterm[i] and not btrunc[i], f"episode {i} continued after ending"
                continue
            o, r, term, trunc, _ = env.step(actions[i])
            obs[i] = o
            lengths[i] += 1
            np.testing.assert_allclose(bobs[i].numpy(), o, rtol=0, atol=1e-6, err_msg=f"dims {dims} ep {i} t {t}")
            np.testing.assert_allclose(
                benv.state[i].reshape(-1).numpy(), env.unwrapped.state, rtol=0, atol=1e-9, err_msg=f"dims {dims} ep {i} t {t}"
            )
            assert float(brew[i]) == r == 1.0
            assert (bool(bterm[i]), bool(btrunc[i])) == (term, trunc), f"dims {dims} ep {i} t {t}"
            if term or trunc:
                alive[i] = False
                ended[i] = "term" if term else "trunc"
        if not any(alive):
            break
    assert not any(alive)
    assert ended[0] == ended[1] == "term" and max(lengths[:2]) < 500
    assert ended[2] == ended[3] == "trunc" and lengths[2] == lengths[3] == 500
    assert benv.done.all()
    assert benv.steps.tolist() == lengths


def test_batched_reset_done_restarts_only_masked():
    benv = BatchedNDCartPole(2, 3)
    benv.reset(torch.Generator().manual_seed(0))
    for _ in range(200):  # constant push: every episode fails
        benv.step(torch.ones(3, dtype=torch.long))
    assert benv.done.all()
    before = benv.state.clone()
    benv.reset_done(torch.tensor([True, False, False]), torch.Generator().manual_seed(1))
    assert benv.done.tolist() == [False, True, True]
    assert benv.steps[0] == 0 and (benv.steps[1:] > 0).all()
    assert torch.equal(benv.state[1:], before[1:])
    assert torch.all(benv.state[0].abs() <= 0.05)


def test_reorder_permutes_episodes():
    benv = BatchedNDCartPole(2, 5)
    benv.reset(torch.Generator().manual_seed(0))
    for t in range(12):  # different actions per episode, so states, steps and done differ
        benv.step(torch.tensor([1, 0, 3, 2, 1]) if t < 11 else torch.tensor([0, 0, 0, 0, 0]))
    benv.done[3] = True
    benv.steps[1] = 7
    state, steps, done = benv.state.clone(), benv.steps.clone(), benv.done.clone()
    perm = torch.tensor([3, 0, 4, 1, 2])
    benv.reorder(perm)
    assert torch.equal(benv.state, state[perm])
    assert torch.equal(benv.steps, steps[perm])
    assert torch.equal(benv.done, done[perm])
    assert torch.equal(benv.observation(), state[perm].reshape(5, 8).float())


def test_reorder_permutes_last_batch_axis():
    benv = BatchedNDCartPole(1, (2, 3))
    benv.set_state(torch.arange(24, dtype=torch.float64).reshape(2, 3, 4) / 1000)
    state = benv.state.clone()
    perm = torch.tensor([[2, 0, 1], [1, 2, 0]])
    benv.reorder(perm)
    for r in range(2):
        assert torch.equal(benv.state[r], state[r][perm[r]])
