"""Atari training: continuing episodes, exact emulator state in checkpoints, the encoder critic, bfloat16."""

import io

import pytest
import torch

from distillhub.dataset import default_body
from distillhub.distill.ppmo import PPMORun
from distillhub.distill.settings import PPMOSettings, family_defaults
from distillhub.envs.training import AtariTrainEnv
from distillhub.errors import DistillhubError
from tests.clitools import run_cli

pytest.importorskip("ale_py")
pytest.importorskip("cv2")


def _play(env: AtariTrainEnv, n: int, actions: torch.Generator, resets: torch.Generator):
    """``n`` random steps; per step the frames' sum, rewards, terminations and truncations."""
    out = []
    for _ in range(n):
        obs, reward, term, trunc = env.step(torch.randint(0, env.n_actions, (len(env.envs),), generator=actions))
        out.append((float(obs.double().sum()), reward.clone(), term.clone(), trunc.clone()))
        env.reset_done(term | trunc, resets)
    return out


def test_emulator_state_round_trips_through_a_weights_only_checkpoint():
    """Save the state mid-episode, play on; a fresh env restored from the saved state (through
    torch.save / torch.load(weights_only=True), so no pickle) plays the same frames, rewards and
    episode ends, including episodes that started before the save and ended after it."""
    actions, resets = torch.Generator().manual_seed(1), torch.Generator().manual_seed(2)
    env = AtariTrainEnv("SpaceInvaders", 3)
    env.reset(torch.Generator().manual_seed(0))
    _play(env, 200, actions, resets)
    buf = io.BytesIO()
    torch.save(env.get_state(), buf)
    saved_gens = actions.get_state(), resets.get_state()
    reference = _play(env, 700, actions, resets)

    other = AtariTrainEnv("SpaceInvaders", 3)
    other.reset(torch.Generator().manual_seed(99))  # another game in progress, then overwritten
    _play(other, 5, torch.Generator().manual_seed(5), torch.Generator())
    buf.seek(0)
    other.set_state(torch.load(buf, weights_only=True))
    actions.set_state(saved_gens[0])
    resets.set_state(saved_gens[1])
    resumed = _play(other, 700, actions, resets)

    ends = sum(int((t | u).sum()) for _, _, t, u in reference)
    assert ends >= 2, "the check needs episodes that end after the save"
    assert sum(float(r.sum()) for _, r, _, _ in reference) > 0
    for a, b in zip(reference, resumed):
        assert a[0] == b[0] and torch.equal(a[1], b[1]) and torch.equal(a[2], b[2]) and torch.equal(a[3], b[3])
    env.close()
    other.close()


def _tiny(**kw) -> PPMOSettings:
    base = {**family_defaults(PPMOSettings, "atari"), "family": "atari", "game": "Pong", "k": 4, "encoder_level": 4,
            "n_envs": 2, "n_steps": 8, "minibatch": 8, "policy_epochs": 1, "eval_every": 0}
    return PPMOSettings(**{**base, **kw})


def test_x_init_states_draws_distinct_frames_from_play_not_copies_of_the_opening_screen(tmp_path):
    """Reset frames are one screen: k of them were exact copies (distance 0), and copies with equal labels
    get equal gradients forever. The instances now come from different moments of random play."""
    run = PPMORun(_tiny(), tmp_path)
    try:
        x = run.data.x.detach().flatten(1)
        dist = torch.cdist(x, x) + torch.diag(torch.full((len(x),), float("inf")))
        assert dist.min() > 1.0, dist
        assert run.data.x.min() >= 0 and run.data.x.max() <= 1  # real frames, scaled to [0, 1]
    finally:
        run.env.close()
    again = PPMORun(_tiny(), tmp_path / "again")  # the same seed draws the same frames
    try:
        assert torch.equal(again.data.x, run.data.x)
    finally:
        again.env.close()


def test_episodes_continue_across_meta_epochs(tmp_path):
    """A slot keeps its episode from one meta-epoch to the next (no restart at each rollout)."""
    run = PPMORun(_tiny(), tmp_path)
    ale = run.env.envs[0].unwrapped.ale
    frames = []
    for _ in range(3):
        run.meta_epoch()
        frames.append(ale.getEpisodeFrameNumber())
    assert frames[0] < frames[1] < frames[2]
    assert frames[2] >= 3 * 8 * 4  # three rollouts of 8 agent steps, 4 frames each, in one episode
    run.env.close()


@pytest.mark.parametrize("critic,level,joint", [("auto", 4, True), ("auto", 3, True), ("separate", 4, False),
                                                ("auto", 0, False)])
def test_critic_choice_and_which_parameters_train(tmp_path, critic, level, joint):
    """The encoder critic is a head above the distilled encoder, trained with it in one backward pass;
    'separate' (and full distillation) keep the paper's own alpha_a-shaped critic."""
    run = PPMORun(_tiny(critic=critic, encoder_level=level), tmp_path)
    assert run.shared_critic is joint
    enc_before = {k: v.detach().clone() for k, v in run.data.encoder.items()}
    head_before = [p.detach().clone() for p in run.critic.parameters()]
    row = run.meta_epoch()
    assert all(not torch.equal(a, b.detach()) for a, b in zip(head_before, run.critic.parameters()))
    for key, value in run.data.encoder.items():
        assert not torch.equal(enc_before[key], value.detach()), key
    assert ("t_critic" in row) is not joint and row["t_rollout"] > 0
    if joint:  # the head has alpha_a's layers [level, 5) with one output, and no convolution of its own below
        n_params = sum(p.numel() for p in run.critic.parameters())
        assert n_params == {4: 512 + 1, 3: 3136 * 512 + 512 + 512 + 1}[level]
    run.env.close()


def test_bfloat16_autocast_trains_in_float32_parameters(tmp_path):
    run = PPMORun(_tiny(precision="bfloat16"), tmp_path)
    row = run.meta_epoch()
    assert run.data.x.dtype == torch.float32 and all(v.dtype == torch.float32 for v in run.data.encoder.values())
    assert torch.isfinite(torch.tensor([row["pg_loss"], row["v_loss"]])).all()
    run.env.close()


def test_auto_precision_is_chosen_for_the_device_and_a_resume_keeps_the_saved_one(tmp_path):
    """Atari's default ``--precision auto`` trains in bfloat16 only where the device computes it natively
    (on CPUs without AMX / AVX512-BF16 torch emulates it, and it is slower); the run records the choice, and a
    resume under ``auto`` keeps the checkpoint's precision, while an explicit other precision is refused."""
    from distillhub.precision import fast_bfloat16, resolve_precision

    native = fast_bfloat16("cpu")
    assert resolve_precision("auto", "cpu") == ("bfloat16" if native else "float32")
    assert resolve_precision("float32") == "float32" and resolve_precision("bfloat16") == "bfloat16"
    assert _tiny().precision == "auto"
    run = PPMORun(_tiny(), tmp_path / "auto")
    assert run.s.precision == ("bfloat16" if native else "float32")
    run.env.close()
    other = "float32" if native else "bfloat16"  # what auto would not pick here
    made = PPMORun(_tiny(precision=other), tmp_path / "made")
    made.meta_epoch()
    state = made.state_dict()
    made.env.close()
    resumed = PPMORun(_tiny(), tmp_path / "made")
    resumed.load_state_dict(state)
    assert resumed.s.precision == other
    resumed.env.close()
    explicit = PPMORun(_tiny(precision=resolve_precision("auto")), tmp_path / "made")
    with pytest.raises(DistillhubError, match="different settings \\(precision\\)"):
        explicit.load_state_dict(state)
    explicit.env.close()


BAD = {
    "unknown-game": (["--game", "Pacmann"], "Atari game"),
    "misspelt-game": (["--game", "Brekout"], "did you mean `Breakout`"),
    "level-5": (["--encoder-level", "5"], "plain RL"),
    "level-negative": (["--encoder-level", "-1"], "--encoder-level must be 0..4"),
    "encoder-critic-without-encoder": (["--encoder-level", "0", "--critic", "encoder"], "needs an encoder"),
    "bad-critic": (["--critic", "shared"], "--critic must be"),
    "bad-precision": (["--precision", "fp8"], "--precision must be"),
}


@pytest.mark.parametrize("extra,message", BAD.values(), ids=BAD.keys())
def test_bad_atari_settings_get_one_line_and_exit_2(tmp_path, extra, message):
    args = ["distill", "atari", "--game", "Pong", "--encoder-level", "4", "--meta-epochs", "1", "--n-envs", "1",
            "--n-steps", "4", "--out", str(tmp_path / "run"), "--no-progress"]
    proc = run_cli(*args, *extra, check=False)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert message in proc.stderr and "Traceback" not in proc.stderr


class _Scripted:
    """A two-slot environment with fixed large rewards, ending slot 0's episode every third step."""

    def __init__(self) -> None:
        self.t = 0

    def step(self, actions):
        self.t += 1
        end = torch.tensor([self.t % 3 == 0, False])
        return torch.zeros(2, 3), torch.tensor([250.0, -7.0]), end, torch.zeros(2, dtype=torch.bool)

    def reset_done(self, done, generator):
        return torch.zeros(2, 3)


def test_reward_clip_trains_on_clipped_rewards_and_tracks_the_raw_score():
    from distillhub.distill.common import EpisodeTracker, collect_rollout

    def rollout(clip: float, scale: float = 1.0):
        tracker = EpisodeTracker(2)
        roll, _ = collect_rollout(lambda o: torch.zeros(2, 4), lambda o: torch.zeros(2, 1), _Scripted(), torch.zeros(2, 3),
                                  6, torch.Generator().manual_seed(0), tracker, gamma=1.0, gae_lambda=1.0,
                                  reward_clip=clip, reward_scale=scale)
        return roll, tracker

    raw, raw_tracker = rollout(0.0)
    clipped, clipped_tracker = rollout(1.0)
    # with a zero critic, gamma = lambda = 1: the return at step 0 of slot 0 is the sum of its episode's rewards
    assert float(raw.returns[0, 0]) == 750.0 and float(clipped.returns[0, 0]) == 3.0
    assert float(clipped.returns[0, 1]) == -6.0  # slot 1 never ends: six clipped rewards of -1
    assert raw_tracker.mean == clipped_tracker.mean == 750.0  # the tracker counts the game score
    # --reward-scale multiplies first, then --reward-clip bounds: 250 * 0.01 = 2.5 a step unclipped, 1 clipped
    scaled, scaled_tracker = rollout(0.0, 0.01)
    assert float(scaled.returns[0, 0]) == pytest.approx(7.5) and float(scaled.returns[0, 1]) == pytest.approx(-0.42)
    both, _ = rollout(1.0, 0.01)
    assert float(both.returns[0, 0]) == 3.0 and float(both.returns[0, 1]) == pytest.approx(-0.42)
    assert scaled_tracker.mean == 750.0


def test_a_rollout_holds_no_autograd_graph_whatever_its_networks_track():
    """PPMO's rollout policy reads the dataset, which requires grad; the rollout's tensors must still be plain
    data, or the first minibatch's backward frees a graph the second one needs."""
    from distillhub.distill.common import EpisodeTracker, collect_rollout

    w = torch.zeros(3, 4, requires_grad=True)
    v = torch.zeros(3, 1, requires_grad=True)
    roll, obs = collect_rollout(lambda o: o @ w, lambda o: o @ v, _Scripted(), torch.zeros(2, 3), 6,
                                torch.Generator().manual_seed(0), EpisodeTracker(2), gamma=0.99, gae_lambda=0.95,
                                reward_scale=0.5)
    assert not any(t.requires_grad for t in (roll.obs, roll.logprobs, roll.advantages, roll.returns, obs))


@pytest.mark.parametrize("flag, value", [("reward_scale", 0.0), ("reward_scale", -1.0), ("reward_scale", float("nan")),
                                         ("reward_clip", -1.0)])
def test_a_reward_transform_that_trains_on_nothing_is_refused_before_any_environment(tmp_path, flag, value):
    import dataclasses

    from distillhub.errors import DistillhubError

    with pytest.raises(DistillhubError, match="--" + flag.replace("_", "-")):
        PPMORun(dataclasses.replace(_tiny(), **{flag: value}), tmp_path)


def test_a_distilled_atari_card_names_alpha_a_as_its_learner(tmp_path):
    """The card's learner spec is the CNN the evaluator trains, not the lambda distribution's MLP default."""
    run = PPMORun(_tiny(), tmp_path)
    try:
        ds = run.current_dataset()
        assert ds.card.meta["learner"]["spec"] == "nature-cnn (alpha_a)"
        # the card's settings leave out the fields Atari ignores, and its "Use" line is a 16 x 1 evaluation
        settings = run._card_settings()
        assert settings["family"] == "atari" and settings["game"] == "Pong" and settings["k"] == 4
        assert "dims" not in settings and "env" not in settings
        body = default_body(ds)
        assert f"distillhub eval {ds.name} --dist lambda --agents 16 --episodes 1\n" in body
        assert "{'" not in body
    finally:
        run.env.close()


def test_shared_encoder_rollout_equals_separate_policy_and_critic_calls(tmp_path):
    """Encoding each observation once for the policy and the value head changes no number."""
    from distillhub.distill.common import EpisodeTracker, collect_rollout

    run = PPMORun(_tiny(), tmp_path)
    learner, data = run.learner, run.data
    spec = run.dist.sample(1, torch.Generator().manual_seed(0))[0]
    theta = learner.init(spec, torch.Generator().manual_seed(1))
    state, obs = run.env.get_state(), run.obs.clone()

    def go(**kw):
        run.env.set_state(state)
        roll, _ = collect_rollout(lambda o: learner.forward(theta, o, spec, data), run.critic, run.env, obs, 5,
                                  torch.Generator().manual_seed(2), EpisodeTracker(2), gamma=0.99, gae_lambda=0.95,
                                  sample=learner.policy.sample, **kw)
        return roll

    with torch.no_grad():
        a = go()
        b = go(policy_value=lambda o: (learner.head(theta, learner.encode(o, data)),
                                       run.critic.head(learner.encode(o, data))))
    for name in ("obs", "actions", "logprobs", "advantages", "returns"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    run.env.close()


def test_init_from_a_dataset_of_another_game_is_refused(tmp_path):
    from distillhub.dataset import Dataset
    from distillhub.families.atari import atari_task
    from distillhub.policies import init_encoder

    enc = {k: v.detach() for k, v in init_encoder(4, torch.Generator().manual_seed(0)).items()}
    ds = Dataset.from_tensors(torch.rand(4, 4, 84, 84), torch.randn(4, 6), 0.02, atari_task("SpaceInvaders", "gymnasium"),
                              name="spaceinvaders-k4-l4", provenance={"kind": "distilled", "algorithm": "ppmo"},
                              extras=enc)
    ds.card.meta["encoder"] = {"level": 4, "architecture": "nature-cnn (alpha_a)", "frozen_at_evaluation": True}
    ds.save(tmp_path / "si")
    proc = run_cli("distill", "atari", "--game", "Pong", "--encoder-level", "4", "--k", "4", "--init-from",
                   str(tmp_path / "si"), "--meta-epochs", "1", "--n-envs", "1", "--n-steps", "4",
                   "--out", str(tmp_path / "run"), "--no-progress", check=False)
    assert proc.returncode == 2 and "SpaceInvadersNoFrameskip-v4" in proc.stderr and "Traceback" not in proc.stderr
    assert "A.L.E" not in proc.stdout + proc.stderr  # refused before any emulator started: the error is the only line
    assert len(proc.stderr.strip().splitlines()) == 1


def _ppo_run_folder(folder, game: str, learner: str = "mlp(L=2,h=64,act=tanh,init=orthogonal)"):
    """A `distillhub rl atari` run folder as the run writes it, before any epoch (its checkpoint.pt)."""
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPOSettings

    run = PPORun(PPOSettings(**{**family_defaults(PPOSettings, "atari"), "family": "atari", "game": game,
                                "n_envs": 1, "n_steps": 4, "minibatch": 4, "learner": learner, "eval_every": 0}), folder)
    run.checkpoint()
    run.env.close()
    return run


def test_init_from_a_ppo_run_takes_its_policys_first_layers_as_the_encoder(tmp_path):
    """Issue 35 part 4 (an optional ladder start, not the paper's setting): `--init-from` a `distillhub rl atari`
    run folder makes the level-l encoder from the first l layers of its alpha_a policy, so the distilled encoder's
    features above them give the PPO policy's own logits; x, y and the inner lr start as without `--init-from`."""
    from distillhub.learners.cnn import cnn_learner_forward, encoder_forward

    ppo = _ppo_run_folder(tmp_path / "ppo", "Pong")
    base = {**family_defaults(PPMOSettings, "atari"), "family": "atari", "game": "Pong", "k": 4, "n_envs": 1,
            "n_steps": 4, "encoder_level": 4, "meta_epochs": 0}
    for level in (1, 4):
        run = PPMORun(PPMOSettings(**{**base, "encoder_level": level, "init_from": str(tmp_path / "ppo")}),
                      tmp_path / f"l{level}")
        fresh = PPMORun(PPMOSettings(**{**base, "encoder_level": level}), tmp_path / f"fresh{level}")
        assert sorted(run.data.encoder) == sorted(fresh.data.encoder) and len(run.data.encoder) == 2 * level
        assert torch.equal(run.data.x, fresh.data.x) and torch.equal(run.data.y, fresh.data.y)
        assert not torch.equal(run.data.encoder["encoder.conv0.weight"], fresh.data.encoder["encoder.conv0.weight"])
        obs = torch.rand(3, 4, 84, 84, generator=torch.Generator().manual_seed(level))
        with torch.no_grad():
            enc = {k: v.detach() for k, v in run.data.encoder.items()}
            above = tuple(p.detach() for p in ppo.params[2 * level:])
            logits = cnn_learner_forward(above, encoder_forward(enc, obs, level), level, shared=True).squeeze(0)
            torch.testing.assert_close(logits, ppo.policy(obs).reshape(logits.shape), rtol=1e-5, atol=1e-6)
        run.env.close()
        fresh.env.close()


@pytest.mark.parametrize("case", ["other game", "not alpha_a", "level 0", "not a run"])
def test_init_from_a_ppo_run_that_cannot_give_the_encoder_is_refused_in_one_line(tmp_path, case):
    folder = tmp_path / "ppo"
    if case == "not a run":
        folder.mkdir()
        torch.save({"weights": torch.zeros(2)}, folder / "checkpoint.pt")
    else:
        _ppo_run_folder(folder, "SpaceInvaders" if case == "other game" else "Pong",
                        "nature_cnn(act=tanh)" if case == "not alpha_a" else "mlp(L=2,h=64,act=tanh,init=orthogonal)")
    level = "0" if case == "level 0" else "3"
    proc = run_cli("distill", "atari", "--game", "Pong", "--encoder-level", level, "--k", "4", "--init-from",
                   str(folder), "--meta-epochs", "1", "--n-envs", "1", "--n-steps", "4", "--out", str(tmp_path / "run"),
                   "--no-progress", check=False)
    want = {"other game": "not Pong", "not alpha_a": "not alpha_a", "level 0": "--encoder-level 1..4",
            "not a run": "not a `distillhub rl` run"}[case]
    assert proc.returncode == 2 and want in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert "A.L.E" not in proc.stdout + proc.stderr and len(proc.stderr.strip().splitlines()) == 1



def test_float32_training_convolutions_run_channels_last_with_the_same_values_and_gradients():
    """Under autograd on the CPU in float32 the Nature CNN's convolutions get channels-last frames
    (issue 35); without autograd (rollouts, evaluation) and under bfloat16 autocast the frames keep
    their layout. The logits and gradients are the default layout's up to float32 rounding."""
    from distillhub.learners import cnn
    from distillhub.learners.spec import LearnerSpec

    frames = torch.rand(6, 4, 84, 84, generator=torch.Generator().manual_seed(0))
    assert cnn.training_layout(frames).is_contiguous(memory_format=torch.channels_last)
    assert not frames.is_contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        assert cnn.training_layout(frames) is frames
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert cnn.training_layout(frames) is frames
    batch = cnn.CNNBatch.init([LearnerSpec.parse("nature_cnn(act=relu)")] * 2, 6, torch.Generator().manual_seed(1))

    def logits_and_grads(channels_last: bool):
        cnn.CHANNELS_LAST = channels_last
        try:
            params = tuple(p.clone().requires_grad_(True) for p in batch.params)
            out = cnn.cnn_learner_forward(params, frames, 0, shared=True)
            grads = torch.autograd.grad(out.pow(2).sum(), params)
        finally:
            cnn.CHANNELS_LAST = True
        return out.detach(), grads

    (ref, ref_g), (out, g) = logits_and_grads(False), logits_and_grads(True)
    assert ref.shape == (2, 6, 6) and torch.allclose(out, ref, rtol=1e-5, atol=1e-6)
    for a, b in zip(g, ref_g, strict=True):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5 * float(b.abs().max()))

def test_frames_cast_once_give_autocasts_own_bits():
    """A minibatch of frames cast once to bfloat16 (for a policy and its critic) gives the bits autocast's own
    cast gives; vector observations and float32 runs are left as they are."""
    from distillhub.policies import NatureCNN
    from distillhub.precision import autocast, frames_for

    frames = torch.rand(5, 4, 84, 84, generator=torch.Generator().manual_seed(0))
    net = NatureCNN(3, torch.Generator().manual_seed(1))
    cast = frames_for(frames, "bfloat16")
    assert cast.dtype == torch.bfloat16
    with autocast("bfloat16"):
        assert torch.equal(net(cast), net(frames))
    vectors = torch.rand(5, 11)
    assert frames_for(vectors, "bfloat16") is vectors and frames_for(frames, "float32") is frames
