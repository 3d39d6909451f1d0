"""The two Atari pipelines on the same action sequence, no-ops disabled: how far apart their frames are."""

import numpy as np
import pytest
import torch

pytest.importorskip("ale_py")
pytest.importorskip("cv2")

from distillhub.envs.atari import BatchedAtari, make_reference_env


@pytest.mark.parametrize("game", ["Pong", "Centipede"])
def test_vector_env_matches_gymnasium_reference_frames(game, capsys):
    ref = make_reference_env(game, noop_max=0)
    fast = BatchedAtari(game, 1, noop_max=0, max_steps=1000)
    r_obs, _ = ref.reset(seed=0)
    f_obs = fast.reset(torch.Generator().manual_seed(0))[0].numpy()
    assert r_obs.shape == f_obs.shape == (4, 84, 84)
    # gymnasium zero-pads the stack at reset, ale-py repeats the first frame: compare the newest frame
    diffs = [np.abs(r_obs[-1] - f_obs[-1]).mean()]
    rng = np.random.default_rng(0)
    r_total = f_total = 0.0
    for t in range(120):
        a = int(rng.integers(ref.action_space.n))
        r_obs, r_rew, r_term, _r_trunc, _ = ref.step(a)
        f_obs, f_rew, f_term, _ = fast.step(torch.tensor([a]))
        r_total += r_rew
        f_total += float(f_rew[0])
        diffs.append(np.abs(r_obs - f_obs[0].numpy()).mean())
        if r_term or bool(f_term[0]):
            break
    fast.close()
    with capsys.disabled():
        print(f"\n{game}: mean |frame difference| over {len(diffs)} steps: mean {np.mean(diffs):.5f}, max {np.max(diffs):.5f}"
              f" (pixel scale [0, 1]); rewards {r_total} vs {f_total}")
    # same emulator, same resize and max-pool: frames agree up to resampling noise, and so does the score
    assert np.mean(diffs) < 0.02
    assert r_total == f_total


def _one_vector_env(game: str, n: int, steps: int, pipeline: str):
    """One vector env over all ``n`` slots, as ``BatchedAtari`` was before its emulators were split."""
    if pipeline == "gymnasium":
        import gymnasium as gym

        return gym.vector.SyncVectorEnv([lambda: make_reference_env(game)] * n)
    from ale_py.vector_env import AtariVectorEnv

    from distillhub.envs.atari import PAPER_SETTINGS, ale_game_id

    return AtariVectorEnv(ale_game_id(game), n, max_num_frames_per_episode=steps * 4 + 4 * 30 + 8, **PAPER_SETTINGS)


@pytest.mark.parametrize("pipeline", ["ale-vector", "gymnasium"])
def test_split_emulators_step_like_one_vector_env(pipeline):
    """The emulator groups (two for ale-vector, seeded slot by slot; one for gymnasium) give the
    frames and rewards of one vector env over all slots."""
    split = BatchedAtari("Centipede", (5, 1), max_steps=60, pipeline=pipeline)
    single = _one_vector_env("Centipede", 5, 60, pipeline)
    assert len(split.parts) == (2 if pipeline == "ale-vector" else 1)

    def frames(raw):
        t = torch.from_numpy(np.asarray(raw))
        return t if pipeline == "gymnasium" else t.float().div_(255.0)

    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=torch.Generator().manual_seed(3)))
    obs = split.reset(torch.Generator().manual_seed(3))
    raw, _ = single.reset(seed=seed)
    assert torch.equal(obs.reshape(5, 4, 84, 84), frames(raw))
    rng = np.random.default_rng(0)
    for _ in range(60):
        a = rng.integers(split.n_actions, size=5)
        obs, reward, _, _ = split.step(torch.tensor(a).reshape(5, 1))
        raw, r, *_ = single.step(a.astype(np.int32))
        assert torch.equal(obs.reshape(5, 4, 84, 84), frames(raw))
        assert reward.flatten().tolist() == np.asarray(r, np.float32).tolist()
    assert bool(split.done.all())  # truncated at max_steps
    split.close()
    single.close()


@pytest.mark.parametrize(("shape", "pipeline"), [((4, 1), "ale-vector"), ((3, 1), "ale-vector"), ((2, 3), "ale-vector"),
                                                 ((4, 1), "gymnasium")])
def test_pipelined_rollout_gives_the_unpipelined_returns(shape, pipeline):
    """``run_episodes`` overlapping one half's CNN with the other half's emulators (ale-vector; the
    gymnasium batch runs unpipelined): the same per-slot returns, steps and generator state as the
    plain loop (CNN, sample, step)."""
    from distillhub.evaluate.rollout import run_episodes, sample_actions
    from distillhub.learners.cnn import CNNBatch
    from distillhub.learners.spec import LearnerSpec

    batch = CNNBatch.init([LearnerSpec(gain=g) for g in (0.5, 1.0, 2.0, 4.0)[: shape[0]]], 18, torch.Generator().manual_seed(1))
    results = []
    with torch.no_grad():
        for pipelined in (False, True):
            env = BatchedAtari("Centipede", shape, max_steps=40, pipeline=pipeline)
            g = torch.Generator().manual_seed(11)
            steps: list[tuple[int, int]] = []
            if pipelined:
                returns = run_episodes(batch.forward, env, g, policy_rows=batch.forward_rows,
                                       on_step=lambda t, running, steps=steps: steps.append((t, running)))
            else:
                obs = env.reset(g)
                returns = torch.zeros(shape)
                while not env.done.all():
                    obs, reward, _, _ = env.step(sample_actions(batch.forward(obs), g))
                    returns += reward
                    steps.append((len(steps) + 1, int((~env.done).sum())))
            env.close()
            results.append((returns, steps, torch.rand(3, generator=g)))
    (r0, s0, g0), (r1, s1, g1) = results
    assert r0.sum() > 0  # the learners score something, so the comparison means something
    assert torch.equal(r0, r1)
    assert s0 == s1 and s0[-1] == (40, 0)
    assert torch.equal(g0, g1)


def test_policy_errors_reach_the_caller():
    """A policy failing mid-way through a pipelined rollout raises in ``run_episodes``, and the env stays usable."""
    from distillhub.evaluate.rollout import run_episodes

    calls = []

    def policy_rows(obs, rows):
        calls.append(rows.start)
        if rows.start and len(calls) > 6:
            raise ValueError("boom")
        return torch.zeros(obs.shape[0], obs.shape[1], 18)

    env = BatchedAtari("Centipede", (4, 1), max_steps=1000)
    with pytest.raises(ValueError, match="boom"):
        run_episodes(policy_rows, env, torch.Generator().manual_seed(0), policy_rows=policy_rows)
    env.close()
    assert len(calls) < 100


def _tv_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a.softmax(-1) - b.softmax(-1)).abs().sum(-1) / 2


@pytest.mark.parametrize("level", [0, 2])
def test_bfloat16_learners_play_like_float32_ones(level):
    """``CNNBatch.cast(torch.bfloat16)``: float32 logits out, action probabilities within a small
    total-variation distance of float32's on real frames, and the pipelined rollout still matches its
    own plain loop slot for slot."""
    from distillhub.evaluate.rollout import run_episodes, sample_actions
    from distillhub.learners.cnn import CNNBatch
    from distillhub.learners.spec import LearnerSpec

    g = torch.Generator().manual_seed(3)
    enc = {}
    if level:
        donor = CNNBatch.init([LearnerSpec()], 18, torch.Generator().manual_seed(4))
        enc = {f"encoder.conv{i}.{k}": donor.params[2 * i + j][0] for i in range(level) for j, k in enumerate(("weight", "bias"))}
    batch = CNNBatch.init([LearnerSpec(gain=v) for v in (1.0, 2.0, 4.0)], 18, g, level=level, encoder=enc)
    x, y = torch.rand(5, 4, 84, 84, generator=g), 3 * torch.randn(5, 18, generator=g)
    trained = batch.trained(x, y, 0.3)
    low = trained.cast(torch.bfloat16)
    assert trained.cast(torch.float32) is trained
    assert all(p.dtype == torch.bfloat16 for p in low.params) and all(v.dtype == torch.bfloat16 for v in low.encoder.values())
    env = BatchedAtari("Centipede", (3, 1), max_steps=1000)
    obs = env.reset(torch.Generator().manual_seed(0))
    tv = []
    with torch.no_grad():
        for _ in range(30):
            hi, lo = trained.forward(obs), low.forward(obs)
            assert lo.dtype == torch.float32 and lo.shape == hi.shape == (3, 1, 18)
            assert hi.std() > 0.5  # logits far enough from uniform that rounding could show
            tv.append(_tv_distance(hi, lo))
            obs, *_ = env.step(sample_actions(hi, g))
    env.close()
    tv = torch.stack(tv)
    assert 0 < tv.mean() < 0.01 and tv.max() < 0.05, (tv.mean(), tv.max())
    returns = []
    with torch.no_grad():
        for pipelined in (False, True):
            env = BatchedAtari("Centipede", (3, 1), max_steps=30)
            g_ep = torch.Generator().manual_seed(9)
            if pipelined:
                returns.append(run_episodes(low.forward, env, g_ep, policy_rows=low.forward_rows))
            else:
                o, total = env.reset(g_ep), torch.zeros(3, 1)
                while not env.done.all():
                    o, r, _, _ = env.step(sample_actions(low.forward(o), g_ep))
                    total += r
                returns.append(total)
            env.close()
    assert torch.equal(returns[0], returns[1])


def _minimal_actions_from_gymnasium(game: str) -> int:
    env = make_reference_env(game)
    try:
        return int(env.action_space.n)
    finally:
        env.close()


@pytest.mark.parametrize("game", ["Centipede", "MsPacman", "Pong", "SpaceInvaders", "Breakout", "MontezumaRevenge"])
def test_action_counts_are_the_minimal_action_sets_gymnasium_plays(game):
    """The paper's four come from a table the authors' files are read against, the rest off the ROM: both
    must be the ``NoFrameskip-v4`` action space gymnasium gives the same game."""
    from distillhub.families.atari import n_actions_of

    assert n_actions_of(game) == _minimal_actions_from_gymnasium(game)


def test_any_ale_game_resolves_by_name_env_id_or_spelling():
    from distillhub.errors import UnknownNameError
    from distillhub.families.atari import ale_games, atari_task, canonical_game
    from distillhub.tasks import parse_task, task_for_env

    assert len(ale_games()) > 50 and {"Breakout", "Pong", "Seaquest"} <= set(ale_games())
    breakout = parse_task("breakout")
    assert (breakout.env_id, breakout.n_actions, breakout.family) == ("BreakoutNoFrameskip-v4", 4, "atari")
    assert task_for_env("SeaquestNoFrameskip-v4").n_actions == 18
    assert canonical_game("SPACEINVADERS") == "SpaceInvaders" and canonical_game("breakout") == "Breakout"
    assert canonical_game("Brekout") is None
    with pytest.raises(UnknownNameError, match="did you mean `Breakout`"):
        atari_task("Brekout")
