"""Gymnasium's MuJoCo ``-v4`` environments stepped without gymnasium: ``mj_step`` on many ``MjData``.

Gymnasium steps each environment through its Python wrappers (``TimeLimit``, ``OrderEnforcing``,
``PassiveEnvChecker``), then the environment's ``step``, which does a dozen small numpy operations on one
environment's ``qpos``/``qvel``. On Hopper that Python costs more than the physics. :class:`MjBatch` keeps one
``MjModel`` and one ``MjData`` per environment, calls ``mujoco.mj_step`` on each in a loop, and computes the
observations, rewards and terminations of the whole batch at once, with the same float64 (and, for
``float32`` actions, float32) operations in the same order as gymnasium's ``*_v4.py``: elementwise
arithmetic and comparisons are exact in either form, and what is not elementwise-exact (a ``**`` of numpy
scalars, ``np.linalg.norm``'s BLAS dot) is done per environment with gymnasium's own expression. Resets draw
their noise from a per-environment generator made as gymnasium's ``Env.reset(seed=...)`` makes it
(``gymnasium.utils.seeding.np_random``), so a seed gives the same episode as in gymnasium.
:class:`MjVectorEnv` adds what gymnasium's ``SyncVectorEnv`` over ``gym.make`` adds: the step limit and the
next-step auto-reset. ``tests/test_mujoco_rollout.py`` checks all of this step for step, bit for bit.

``mujoco.rollout`` (multi-threaded open-loop rollouts) cannot serve here: it restarts every rollout from a
``mjSTATE_FULLPHYSICS`` state, which lacks the solver's warm start (``qacc_warmstart``) that gymnasium's
environments carry from one step to the next, and it returns states only, while InvertedDoublePendulum and
Reacher observe quantities (``site_xpos``, ``xpos``, ``qfrc_constraint``) that ``mj_step`` leaves from its
last sub-step. Neither could be reproduced bit for bit.

Gymnasium calls ``mj_rnePostConstraint`` after every step; it only fills ``cacc``, ``cfrc_int`` and
``cfrc_ext``, which none of the supported environments reads (Ant and Humanoid do: they stay on gymnasium)
and which ``mj_step`` never reads, so it is skipped here.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol

import numpy as np

from distillhub.constants import MUJOCO_BACKEND, env
from distillhub.errors import DistillhubError

__all__ = ["BACKENDS", "BACKEND_VAR", "RULES", "MjBatch", "MjRules", "MjVectorEnv", "MuJoCoBatch", "choose_backend",
           "supports"]

BACKENDS = ("auto", "mjbatch", "gymnasium")
BACKEND_VAR = MUJOCO_BACKEND


def _stack(datas: Sequence[Any], field: str) -> np.ndarray:
    return np.stack([getattr(d, field) for d in datas])


class MjRules(ABC):
    """One gymnasium ``-v4`` environment's rules with its default arguments: reset noise, observation,
    reward and termination, over a batch of ``MjData``."""

    env_id: ClassVar[str]
    frame_skip: ClassVar[int]

    def __init__(self, model: Any) -> None:
        self.model = model
        self.dt = model.opt.timestep * self.frame_skip  # MujocoEnv.dt

    @abstractmethod
    def reset_state(self, rng: np.random.Generator, qpos0: np.ndarray, qvel0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``reset_model``'s noisy ``(qpos, qvel)``, drawn from ``rng`` in gymnasium's order."""

    @abstractmethod
    def observe(self, datas: Sequence[Any]) -> np.ndarray:
        """``_get_obs`` of every environment, ``[len(datas), obs]`` float64."""

    def before(self, datas: Sequence[Any]) -> Any:
        """What the reward needs from before the physics step."""
        return _stack(datas, "qpos")[:, 0]  # x_position_before

    @abstractmethod
    def outcome(self, datas: Sequence[Any], actions: np.ndarray, before: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(observation, reward, terminated)`` after the physics step, from ``actions`` as passed to ``step``."""


class _Locomotion(MjRules):
    """Hopper, Walker2d, HalfCheetah: forward velocity minus a control cost; observations ``qpos[1:]`` and
    ``qvel`` (clipped to +-10 where ``clip_velocity``)."""

    ctrl_cost_weight: ClassVar[float]
    clip_velocity: ClassVar[bool] = True
    forward_reward_weight = 1.0

    def observe(self, datas):
        return self._obs(_stack(datas, "qpos"), _stack(datas, "qvel"))

    def _obs(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        velocity = np.clip(qvel, -10, 10) if self.clip_velocity else qvel
        return np.concatenate((qpos[:, 1:], velocity), axis=1)

    def outcome(self, datas, actions, before):
        qpos, qvel = _stack(datas, "qpos"), _stack(datas, "qvel")
        x_velocity = (qpos[:, 0] - before) / self.dt
        ctrl_cost = self.ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        forward_reward = self.forward_reward_weight * x_velocity
        reward, terminated = self._reward(qpos, qvel, forward_reward, ctrl_cost)
        return self._obs(qpos, qvel), reward, terminated

    @abstractmethod
    def _reward(self, qpos, qvel, forward_reward, ctrl_cost) -> tuple[np.ndarray, np.ndarray]: ...


class _Healthy(_Locomotion):
    """Hopper and Walker2d: a healthy bonus, and termination once unhealthy (``terminate_when_unhealthy``)."""

    healthy_reward = 1.0
    reset_noise_scale = 0.005

    @abstractmethod
    def is_healthy(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray: ...

    def _reward(self, qpos, qvel, forward_reward, ctrl_cost):
        rewards = forward_reward + self.healthy_reward  # terminate_when_unhealthy: the bonus is paid every step
        return rewards - ctrl_cost, ~self.is_healthy(qpos, qvel)

    def reset_state(self, rng, qpos0, qvel0):
        low, high = -self.reset_noise_scale, self.reset_noise_scale
        qpos = qpos0 + rng.uniform(low=low, high=high, size=self.model.nq)
        qvel = qvel0 + rng.uniform(low=low, high=high, size=self.model.nv)
        return qpos, qvel


class Hopper(_Healthy):
    env_id = "Hopper-v4"
    frame_skip = 4
    ctrl_cost_weight = 0.001

    def is_healthy(self, qpos, qvel):
        z, angle = qpos[:, 1], qpos[:, 2]
        state = np.concatenate((qpos[:, 2:], qvel), axis=1)  # state_vector()[2:]
        healthy_state = np.all(np.logical_and(-100.0 < state, state < 100.0), axis=1)
        return healthy_state & (0.7 < z) & (z < float("inf")) & (-0.2 < angle) & (angle < 0.2)


class Walker2d(_Healthy):
    env_id = "Walker2d-v4"
    frame_skip = 4
    ctrl_cost_weight = 0.001

    def is_healthy(self, qpos, qvel):
        z, angle = qpos[:, 1], qpos[:, 2]
        return (0.8 < z) & (z < 2.0) & (-1.0 < angle) & (angle < 1.0)


class HalfCheetah(_Locomotion):
    env_id = "HalfCheetah-v4"
    frame_skip = 5
    ctrl_cost_weight = 0.1
    clip_velocity = False
    reset_noise_scale = 0.1

    def _reward(self, qpos, qvel, forward_reward, ctrl_cost):
        return forward_reward - ctrl_cost, np.zeros(len(qpos), dtype=bool)

    def reset_state(self, rng, qpos0, qvel0):
        scale = self.reset_noise_scale
        qpos = qpos0 + rng.uniform(low=-scale, high=scale, size=self.model.nq)
        qvel = qvel0 + scale * rng.standard_normal(self.model.nv)
        return qpos, qvel


class InvertedDoublePendulum(MjRules):
    env_id = "InvertedDoublePendulum-v4"
    frame_skip = 5

    def observe(self, datas):
        qpos = _stack(datas, "qpos")
        angles = np.ascontiguousarray(qpos[:, 1:])
        return np.concatenate([qpos[:, :1], np.sin(angles), np.cos(angles), np.clip(_stack(datas, "qvel"), -10, 10),
                               np.clip(_stack(datas, "qfrc_constraint"), -10, 10)], axis=1)

    def before(self, datas):
        return None

    def outcome(self, datas, actions, before):
        n = len(datas)
        reward, terminated = np.empty(n), np.empty(n, dtype=bool)
        for i, d in enumerate(datas):  # numpy-scalar ``**`` (libm pow): gymnasium's expression, env by env
            x, _, y = d.site_xpos[0]
            dist_penalty = 0.01 * x**2 + (y - 2) ** 2
            v1, v2 = d.qvel[1:3]
            vel_penalty = 0.001 * v1**2 + 0.005 * v2**2
            reward[i] = 10 - dist_penalty - vel_penalty
            terminated[i] = bool(y <= 1)
        return self.observe(datas), reward, terminated

    def reset_state(self, rng, qpos0, qvel0):
        qpos = qpos0 + rng.uniform(low=-0.1, high=0.1, size=self.model.nq)
        qvel = qvel0 + rng.standard_normal(self.model.nv) * 0.1
        return qpos, qvel


class Reacher(MjRules):
    env_id = "Reacher-v4"
    frame_skip = 2

    def __init__(self, model):
        import mujoco

        super().__init__(model)
        self.fingertip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "fingertip")
        self.target = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")

    def _vec(self, datas) -> np.ndarray:
        xpos = _stack(datas, "xpos")
        return xpos[:, self.fingertip] - xpos[:, self.target]  # get_body_com("fingertip") - get_body_com("target")

    def observe(self, datas):
        qpos = _stack(datas, "qpos")
        theta = np.ascontiguousarray(qpos[:, :2])
        return np.concatenate([np.cos(theta), np.sin(theta), qpos[:, 2:], _stack(datas, "qvel")[:, :2], self._vec(datas)],
                              axis=1)

    def before(self, datas):
        return self._vec(datas)

    def outcome(self, datas, actions, before):
        reward_dist = -np.array([np.linalg.norm(v) for v in before])  # a BLAS dot: env by env, as gymnasium
        reward_ctrl = -np.square(actions).sum(axis=1)
        return self.observe(datas), reward_dist + reward_ctrl, np.zeros(len(datas), dtype=bool)

    def reset_state(self, rng, qpos0, qvel0):
        qpos = rng.uniform(low=-0.1, high=0.1, size=self.model.nq) + qpos0
        while True:
            goal = rng.uniform(low=-0.2, high=0.2, size=2)
            if np.linalg.norm(goal) < 0.2:
                break
        qpos[-2:] = goal
        qvel = qvel0 + rng.uniform(low=-0.005, high=0.005, size=self.model.nv)
        qvel[-2:] = 0
        return qpos, qvel


RULES: dict[str, type[MjRules]] = {r.env_id: r for r in (Hopper, HalfCheetah, InvertedDoublePendulum, Reacher, Walker2d)}


def supports(env_id: str) -> bool:
    """Whether :class:`MjBatch` reproduces ``env_id`` (others stay on gymnasium)."""
    return env_id in RULES


def choose_backend(env_id: str, backend: str | None = None) -> str:
    """``"mjbatch"`` or ``"gymnasium"`` for ``env_id``. ``backend`` (default: the environment variable
    ``DISTILLHUB_MUJOCO_BACKEND``, else ``"auto"``): ``"auto"`` takes :class:`MjBatch` where it reproduces the
    environment, ``"gymnasium"`` always gymnasium (to compare or time the two), ``"mjbatch"`` insists."""
    chosen = backend if backend is not None else env(BACKEND_VAR) or "auto"
    if chosen not in BACKENDS:
        raise DistillhubError(f"MuJoCo backend must be one of {', '.join(BACKENDS)}, got `{chosen}` "
                              f"({'the argument' if backend is not None else BACKEND_VAR})")
    if chosen == "mjbatch" and not supports(env_id):
        raise DistillhubError(f"the mjbatch backend reproduces {', '.join(RULES)}, not {env_id}: use auto or gymnasium")
    return "mjbatch" if chosen != "gymnasium" and supports(env_id) else "gymnasium"


class MuJoCoBatch(Protocol):
    """``n`` MuJoCo environments of one id, stepped together (:class:`MjBatch`, or gymnasium's environments one
    by one): what :class:`distillhub.envs.training.MuJoCoTrainEnv` steps and checkpoints."""

    model: Any  # the MjModel of every environment (gymnasium's are identical copies)
    datas: list[Any]  # one MjData per environment
    spec: Any  # gymnasium's EnvSpec
    action_space: Any
    obs_dim: int

    def reset(self, i: int, seed: int | None = None) -> np.ndarray: ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...

    def close(self) -> None: ...


def _template(env_id: str) -> Any:
    """One gymnasium environment of ``env_id``: its spec, model, frame skip and action space are the reference."""
    import warnings

    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gym.make(env_id)


class MjBatch:
    """``n`` environments of a supported gymnasium ``-v4`` MuJoCo id: one shared ``MjModel`` (gymnasium's own,
    taken from one environment it made), one ``MjData`` and one reset generator per environment.

    ``reset(i, seed)`` is ``env.unwrapped.reset(seed=seed)`` of environment ``i``; ``step(actions, index)`` is
    ``env.unwrapped.step(actions[j])`` for environment ``index[j]`` (every environment by default).
    """

    def __init__(self, env_id: str, n: int) -> None:
        import mujoco

        if env_id not in RULES:
            raise ValueError(f"MjBatch reproduces {', '.join(RULES)}, not {env_id}")
        self._mj = mujoco
        made = _template(env_id)
        self.spec = made.spec  # the registered one (the unwrapped env's has no step limit)
        template = made.unwrapped
        self.model = template.model
        self.rules = RULES[env_id](self.model)
        if template.frame_skip != self.rules.frame_skip:
            raise ValueError(f"{env_id}: gymnasium steps {template.frame_skip} frames, the rules {self.rules.frame_skip}")
        self.action_space = template.action_space
        self.obs_dim = int(np.prod(template.observation_space.shape))
        self.qpos0, self.qvel0 = template.init_qpos, template.init_qvel
        template.close()
        self.datas = [mujoco.MjData(self.model) for _ in range(n)]
        self.rngs: list[np.random.Generator | None] = [None] * n

    def __len__(self) -> int:
        return len(self.datas)

    def reset(self, i: int, seed: int | None = None) -> np.ndarray:
        """Start environment ``i``'s next episode (``seed``: a fresh generator, as ``Env.reset(seed=...)``); its observation."""
        from gymnasium.utils import seeding

        rng = self.rngs[i]
        if seed is not None or rng is None:  # Env.reset: a seed makes a new generator, else the env's goes on
            rng = self.rngs[i] = seeding.np_random(seed)[0]
        mj, d = self._mj, self.datas[i]
        mj.mj_resetData(self.model, d)
        qpos, qvel = self.rules.reset_state(rng, self.qpos0, self.qvel0)
        d.qpos[:] = qpos  # MujocoEnv.set_state (act is empty: these models have no actuator state)
        d.qvel[:] = qvel
        mj.mj_forward(self.model, d)
        return self.rules.observe([d])[0]

    def step(self, actions: np.ndarray, index: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step environments ``index`` (all by default) by ``actions`` (a row each, float32 or float64 as gymnasium
        would get them); ``(observation, reward, terminated)`` of those environments."""
        datas = self.datas if index is None else [self.datas[i] for i in index]
        before = self.rules.before(datas)
        step, model, skip = self._mj.mj_step, self.model, self.rules.frame_skip
        for d, a in zip(datas, actions):
            d.ctrl[:] = a
            step(model, d, skip)
        return self.rules.outcome(datas, actions, before)

    def close(self) -> None:
        self.datas = []


class MjVectorEnv:
    """What BatchedMuJoCo uses of ``gym.make_vec(env_id, n, vectorization_mode="sync")``, over an :class:`MjBatch`:
    ``reset(seed=s)`` seeds environment ``i`` with ``s + i``; ``step`` returns float64 rewards, truncates at the
    registered step limit (``TimeLimit``) and restarts an ended environment on its next step instead of stepping
    it (gymnasium's ``NEXT_STEP`` auto-reset: observation of the new episode, reward 0, not ended).

    ``step(actions, active=mask)`` steps only the environments in ``mask``; the others keep their observation,
    earn 0 and are neither stepped nor restarted. Gymnasium has no such option: it serves callers that ignore
    those environments (BatchedMuJoCo's finished slots under frozen statistics).
    """

    def __init__(self, env_id: str, num_envs: int, *, max_episode_steps: int | None = None) -> None:
        self.batch = MjBatch(env_id, num_envs)
        self.num_envs = num_envs
        limit = max_episode_steps if max_episode_steps is not None else self.batch.spec.max_episode_steps
        self.limit: int | None = limit
        self.single_action_space = self.batch.action_space
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._obs = np.zeros((num_envs, self.batch.obs_dim))

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        for i in range(self.num_envs):
            self._obs[i] = self.batch.reset(i, None if seed is None else seed + i)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        return self._obs.copy(), {}

    def step(self, actions: np.ndarray, active: np.ndarray | None = None):
        n = self.num_envs
        go = ~self._autoreset if active is None else ~self._autoreset & active
        restart = self._autoreset if active is None else self._autoreset & active
        reward, term, trunc = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        index = np.flatnonzero(go)
        if index.size:
            obs, reward[index], term[index] = self.batch.step(actions[index], index.tolist())
            self._obs[index] = obs
            self._elapsed[index] += 1
            if self.limit is not None:
                trunc[index] = self._elapsed[index] >= self.limit
        for i in np.flatnonzero(restart).tolist():
            self._obs[i] = self.batch.reset(i)
            self._elapsed[i] = 0
        if active is None:
            self._autoreset = term | trunc
        else:
            self._autoreset = np.where(active, term | trunc, self._autoreset)
        return self._obs.copy(), reward, term, trunc, {}

    def close(self) -> None:
        self.batch.close()
