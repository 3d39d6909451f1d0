"""The generic gymnasium family and the family registry: tasks from any registered environment, evaluation
through gymnasium's vector env, training environments that checkpoint exactly, and third-party families."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
import torch

from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import evaluate, evaluate_random
from distillhub.families import TaskFamily, families, get_family, register_family
from distillhub.families.gym import GymTrainEnv
from distillhub.tasks import parse_task, task_for_env, task_from_dict


def test_tasks_come_from_the_environment_spaces():
    acro = task_for_env("Acrobot-v1")
    assert (acro.family, acro.name, acro.obs_shape, acro.action_space, acro.n_actions) == ("gym", "acrobot", (6,),
                                                                                          "discrete", 3)
    assert parse_task("acrobot") == acro and parse_task("acrobot-v1") == acro
    pend = task_for_env("Pendulum-v1")
    assert (pend.action_space, pend.n_actions, pend.k_min) == ("continuous", 1, 1)
    assert acro.label == "Acrobot-v1" and acro.k_min == 3
    # the families that know an id claim it before the generic one
    assert task_for_env("Hopper-v4").family == "mujoco" and task_for_env("PongNoFrameskip-v4").family == "atari"
    assert [f.name for f in families()][-1] == "gym"


def test_non_flat_observations_are_refused_in_one_line():
    with pytest.raises(DistillhubError, match="flat Box observation"):
        task_for_env("FrozenLake-v1")  # a Discrete observation


def test_the_card_stores_the_family_and_reads_it_back():
    acro = task_for_env("Acrobot-v1")
    d = acro.to_dict()
    assert d["family"] == "gym" and task_from_dict(d) == acro
    # cards written before the family was data still read: the family that knows the id claims it
    hopper = task_for_env("Hopper-v4").to_dict()
    del hopper["family"]
    assert task_from_dict(hopper).family == "mujoco"


def _dataset(task, k=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return Dataset.from_tensors(torch.randn(k, task.obs_dim, generator=g), torch.randn(k, task.n_actions, generator=g),
                                torch.tensor(0.02), task, name=f"toy-{task.name}", provenance={"kind": "test"})


def test_random_agent_and_learners_score_on_acrobot():
    acro = task_for_env("Acrobot-v1")
    r = evaluate_random(acro, n_agents=2, n_episodes=2, seed=0, max_steps=60)
    assert np.all(r.scores == -60.0)  # a random Acrobot swings up in far more than 60 steps: -1 per step
    a = evaluate(_dataset(acro), "lambda", n_learners=3, n_episodes=2, seed=5, max_steps=50)
    b = evaluate(_dataset(acro), "lambda", n_learners=3, n_episodes=2, seed=5, max_steps=50)
    assert a.scores.shape == (3,) and np.array_equal(a.scores, b.scores) and np.all(a.scores == -50.0)


def test_continuous_gym_tasks_play_gaussian_learners_without_normalisation():
    pend = task_for_env("Pendulum-v1")
    r = evaluate(_dataset(pend, k=8), "lambda", n_learners=2, n_episodes=2, seed=0, max_steps=30)
    assert np.all(np.isfinite(r.scores)) and np.all(r.scores < 0)  # Pendulum's reward is a cost, <= 0
    with pytest.raises(DistillhubError, match="--obs-norm warmup is for MuJoCo"):
        evaluate(_dataset(pend, k=8), "lambda", n_learners=2, n_episodes=1, seed=0, obs_norm="warmup")


def test_the_vector_env_plays_what_gymnasium_plays_step_by_step():
    acro = task_for_env("Acrobot-v1")
    env = acro.batched_env((1, 2), max_steps=40)
    obs = env.reset(torch.Generator().manual_seed(3))
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=torch.Generator().manual_seed(3)))
    refs = [gym.make("Acrobot-v1") for _ in range(2)]
    ref_obs = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(refs)])  # make_vec seeds slot i with seed + i
    assert torch.equal(obs.reshape(2, -1), torch.as_tensor(ref_obs))
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.integers(0, 3, 2)
        obs, reward, _, _ = env.step(torch.as_tensor(a).reshape(1, 2))
        steps = [e.step(int(ai)) for e, ai in zip(refs, a)]
        assert torch.equal(obs.reshape(2, -1), torch.as_tensor(np.stack([s[0] for s in steps])))
        assert torch.equal(reward.reshape(2), torch.as_tensor([s[1] for s in steps], dtype=torch.float32))


def test_training_env_state_round_trips_exactly():
    acro = task_for_env("Acrobot-v1")
    g = torch.Generator().manual_seed(1)
    a = GymTrainEnv(acro, 3)
    a.reset(g)
    actions = torch.randint(0, 3, (60, 3), generator=torch.Generator().manual_seed(2))
    for t in range(30):
        a.step(actions[t])
    saved = a.get_state()
    saved = torch.load(_roundtrip(saved), weights_only=True)
    b = GymTrainEnv(acro, 3)
    b.set_state(saved)
    for t in range(30, 60):
        oa, ra, ta, ua = a.step(actions[t])
        ob, rb, tb, ub = b.step(actions[t])
        assert torch.equal(oa, ob) and torch.equal(ra, rb) and torch.equal(ta, tb) and torch.equal(ua, ub)


def _roundtrip(state):
    import io

    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return buf


def test_ppmo_distils_a_gym_task_and_names_it(tmp_path):
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings, family_defaults

    s = PPMOSettings(**{**family_defaults(PPMOSettings, "gym"), "family": "gym", "env": "Acrobot-v1", "k": 4,
                        "meta_epochs": 2, "eval_every": 0, "n_envs": 2, "n_steps": 16, "minibatch": 16,
                        "final_learners": 2, "final_episodes": 1})
    run = PPMORun(s, tmp_path / "run")
    ds = run.run(resume=False, progress=False)
    assert ds.name == "acrobot-k4" and ds.task.family == "gym" and ds.card.meta["task"]["family"] == "gym"
    assert Dataset.load(tmp_path / "run" / "dataset").task == ds.task


class _Toy(TaskFamily):
    name = "toy"

    def task_for_name(self, name):
        from distillhub.tasks import Task

        return Task(name="toy", env_id="Toy-v0", obs_shape=(2,), n_actions=2, family="toy") if name == "toy" else None


def test_a_registered_family_is_asked_before_the_generic_one():
    register_family(_Toy)
    try:
        assert parse_task("toy").impl is get_family("toy")
        assert [f.name for f in families()][-2:] == ["toy", "gym"]
        with pytest.raises(DistillhubError, match="already registered"):
            register_family(type("Other", (TaskFamily,), {"name": "toy"}))
    finally:
        from distillhub import tasks as registry

        registry._REGISTRY.pop("toy")


def test_a_package_adds_a_family_through_its_entry_point(tmp_path):
    (tmp_path / "toyfam.py").write_text(textwrap.dedent("""
        from distillhub.families import TaskFamily

        class ToyFamily(TaskFamily):
            name = "toy"
            summary = "a toy family"
    """))
    dist = tmp_path / "toyfam-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: toyfam\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[distillhub.families]\ntoy = toyfam:ToyFamily\n")
    code = "from distillhub.families import get_family; print(get_family('toy').summary)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert out.stdout.strip() == "a toy family"
