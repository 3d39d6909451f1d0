"""Any registered gymnasium environment with a flat ``Box`` observation and a ``Discrete`` or ``Box`` action
space (Acrobot-v1, CartPole-v1, MountainCarContinuous-v0, Pendulum-v1, LunarLander-v3 where Box2D
installs): MLP learners (categorical or Gaussian), raw observations, evaluated through gymnasium's own
vector environment. This one file is the whole family: tasks, environments, training environment.

Short names are the environment's name in lower case (``acrobot`` for the newest registered
``Acrobot-v<N>``; ``acrobot-v1`` for a given version), so ``distillhub distill gym --env Acrobot-v1 --k 4``
makes ``acrobot-k4``.
"""

from __future__ import annotations

import re
import warnings
from functools import cache
from typing import Any, ClassVar

from distillhub.errors import DistillhubError, InvalidDatasetError
from distillhub.families.base import TaskFamily

__all__ = ["GymEpisodes", "GymFamily", "GymTrainEnv", "gym_task"]

_VERSION = re.compile(r"^(?P<base>.+)-v(?P<v>\d+)$")


def _make(env_id: str):
    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return gym.make(env_id)
        except gym.error.DependencyNotInstalled as exc:
            raise DistillhubError(f"{env_id} needs a package gymnasium does not have here: {exc}") from None


def _registered() -> dict[str, str]:
    """gymnasium's ids without a namespace, by lower-case id."""
    import gymnasium as gym

    return {i.lower(): i for i in gym.registry if "/" not in i}


def _short_name(env_id: str) -> str:
    m = _VERSION.match(env_id)
    if m is None:
        return env_id.lower()
    newest = max((int(n.group("v")) for i in _registered().values() if (n := _VERSION.match(i))
                  and n.group("base") == m.group("base")), default=int(m.group("v")))
    return m.group("base").lower() if int(m.group("v")) == newest else env_id.lower()


@cache
def gym_task(env_id: str):
    """The task of gymnasium environment ``env_id``, read off its spaces (made once and closed)."""
    import gymnasium as gym

    from distillhub.tasks import Task

    env = _make(env_id)
    try:
        obs, act = env.observation_space, env.action_space
    finally:
        env.close()
    if not isinstance(obs, gym.spaces.Box) or len(obs.shape) != 1:
        raise DistillhubError(f"{env_id} observes {obs}; the gym family takes a flat Box observation (an image "
                              "environment needs a CNN family such as atari)")
    if isinstance(act, gym.spaces.Discrete):
        space, n = "discrete", int(act.n)
    elif isinstance(act, gym.spaces.Box) and len(act.shape) == 1:
        space, n = "continuous", int(act.shape[0])
    else:
        raise DistillhubError(f"{env_id} acts in {act}; the gym family takes a Discrete or a flat Box action space")
    return Task(name=_short_name(env_id), env_id=env_id, obs_shape=(int(obs.shape[0]),), action_space=space,
                n_actions=n, preprocessing="none (raw observations)", family="gym")


class GymFamily(TaskFamily):
    name = "gym"
    summary = "any gymnasium environment with a flat Box observation (--env Acrobot-v1, Pendulum-v1 ...): MLP learners"
    settings_defaults: ClassVar[dict[str, Any]] = {"env": "Acrobot-v1"}
    settings_skip = ("family", "dims", "game", "encoder_level", "precision", "critic")

    def task_for_name(self, name: str):
        ids = _registered()
        if name.lower() in ids:  # acrobot-v1
            return gym_task(ids[name.lower()])
        versions = [(int(m.group("v")), i) for i in ids.values() if (m := _VERSION.match(i)) and m.group("base").lower() == name]
        return gym_task(max(versions)[1]) if versions else None

    def task_for_env(self, env_id: str):
        return gym_task(env_id) if env_id in _registered().values() else None

    def task_from_card(self, d: dict[str, Any]):
        env_id = d.get("env_id")
        if d.get("family") != self.name or not isinstance(env_id, str):
            return None
        if env_id not in _registered().values():
            raise InvalidDatasetError(f"card field `task.env_id`: {env_id} is not a registered gymnasium environment "
                                      "here (a package that registers it may be missing)", field="task.env_id")
        return gym_task(env_id)

    def task_from_settings(self, settings):
        task = self.task_for_env(settings.env)
        if task is None:
            raise DistillhubError(f"--env must be a registered gymnasium id such as Acrobot-v1 or Pendulum-v1, "
                                  f"got `{settings.env}`")
        return task

    def known_names(self) -> list[str]:
        return ["acrobot", "cartpole", "mountaincar", "mountaincarcontinuous", "pendulum"]

    def known_env_ids(self) -> list[str]:
        return ["Acrobot-v1", "CartPole-v1", "MountainCar-v0", "MountainCarContinuous-v0", "Pendulum-v1"]

    def eval_env(self, task, batch_shape, *, device="cpu", max_steps=None, norm=None):
        return GymEpisodes(task, batch_shape, device=device, max_steps=max_steps)

    def train_env(self, task, n_envs: int):
        return GymTrainEnv(task, n_envs)

    def random_sample(self, task, device):
        if task.action_space != "continuous":
            return None
        from distillhub.envs.vector import uniform_box_sampler

        return uniform_box_sampler(task.env_id, device)


def _bounds(task, space):
    """The float32 ``(low, high)`` of a continuous task's action ``space`` (None for discrete actions)."""
    import torch

    if task.action_space != "continuous":
        return None
    return tuple(torch.as_tensor(b, dtype=torch.float32) for b in (space.low, space.high))


def _actions(task, bounds, actions):
    """Learner actions as the numpy array a gymnasium environment steps on (continuous ones clipped)."""
    import torch

    if bounds is None:
        return actions.reshape(-1).cpu().numpy().astype("int64")
    a = actions.reshape(-1, task.n_actions).cpu().float()
    return torch.maximum(torch.minimum(a, bounds[1]), bounds[0]).numpy()


class GymEpisodes:
    """One episode per slot of a ``batch_shape`` batch, stepped through ``gymnasium.make_vec`` (sync)."""

    def __new__(cls, task, batch_shape, *, device="cpu", max_steps=None):
        import gymnasium as gym
        import torch

        from distillhub.envs.vector import VectorEpisodes

        class _Episodes(VectorEpisodes):
            def __init__(self) -> None:
                super().__init__(batch_shape, device=device, max_steps=max_steps)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    self.env = gym.make_vec(task.env_id, num_envs=self.n_envs, vectorization_mode="sync")
                self.bounds = _bounds(task, self.env.single_action_space)

            def _to_obs(self, raw):
                return torch.as_tensor(raw, dtype=torch.float32).reshape(*self.batch_shape, -1).to(self.device)

            def _to_actions(self, actions):
                return _actions(task, self.bounds, actions)

        return _Episodes()


class GymTrainEnv:
    """``n_envs`` gymnasium environments stepped in turn, each auto-reset (seeded from the run's generator)
    when its episode ends. A checkpoint saves each environment's ``unwrapped.state`` and step count, which
    restores classic-control environments exactly; an environment without a ``state`` array (Box2D)
    resumes with fresh episodes, and the run says so."""

    norm = None  # raw observations (distillhub.envs.protocols.TrainEnv.norm)

    def __init__(self, task, n_envs: int) -> None:
        made = [_make(task.env_id) for _ in range(n_envs)]
        self.task = task
        self.limit = made[0].spec.max_episode_steps if made[0].spec else None
        self.envs = [e.unwrapped for e in made]  # the step limit is counted here, not by TimeLimit
        self.bounds = _bounds(task, made[0].action_space)
        self.steps = [0] * n_envs
        self.obs: list[Any] = [None] * n_envs

    def _stack(self):
        import numpy as np
        import torch

        return torch.as_tensor(np.stack(self.obs), dtype=torch.float32)

    def reset(self, generator):
        from distillhub.envs.training import _seed

        for i, e in enumerate(self.envs):
            self.obs[i], _ = e.reset(seed=_seed(generator))
            self.steps[i] = 0
        return self._stack()

    def step(self, actions):
        import numpy as np
        import torch

        a = _actions(self.task, self.bounds, actions)
        n = len(self.envs)
        reward, term, trunc = np.zeros(n, dtype=np.float32), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for i, e in enumerate(self.envs):
                self.obs[i], reward[i], term[i], trunc[i], _ = e.step(a[i])
                self.steps[i] += 1
                trunc[i] = (trunc[i] or (self.limit is not None and self.steps[i] >= self.limit)) and not term[i]
        return self._stack(), torch.from_numpy(reward), torch.from_numpy(term), torch.from_numpy(trunc)

    def reset_done(self, done, generator):
        from distillhub.envs.training import _seed

        for i in done.nonzero().flatten().tolist():
            self.obs[i], _ = self.envs[i].reset(seed=_seed(generator))
            self.steps[i] = 0
        return self._stack()

    def get_state(self) -> dict[str, Any]:
        import numpy as np
        import torch

        states = [getattr(e, "state", None) for e in self.envs]
        exact = all(s is not None for s in states)
        out: dict[str, Any] = {"steps": torch.tensor(self.steps), "obs": self._stack(), "exact": exact}
        if exact:
            out["state"] = [torch.from_numpy(np.array(s, dtype=np.float64)) for s in states]
        return out

    def set_state(self, st: dict[str, Any]) -> None:
        import numpy as np

        if not st["exact"]:
            warnings.warn(f"{self.task.env_id} has no state array to restore: the resumed run starts fresh episodes",
                          stacklevel=2)
            return
        for e, s in zip(self.envs, st["state"]):
            old = getattr(e, "state", None)  # None before the first reset
            e.state = s.numpy().astype(old.dtype if isinstance(old, np.ndarray) else np.float64)
        self.steps = [int(v) for v in st["steps"]]
        self.obs = list(st["obs"].numpy().astype(np.float64))

    def close(self) -> None:
        for e in self.envs:
            e.close()
