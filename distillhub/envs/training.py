"""Auto-resetting environments for training (PPMO and PPO), with state that checkpoints exactly.

The evaluator's batches play one episode per slot; training wants the opposite: every slot
keeps playing, a finished episode is replaced by a fresh one at once, and the whole state
(physics, step counters, normaliser) goes into a checkpoint so that ``--resume`` continues bit
for bit. All training environments share one interface (:class:`distillhub.envs.protocols.TrainEnv`)::

    obs = env.reset(generator)
    next_obs, reward, terminated, truncated = env.step(actions)   # next_obs: the step's own result
    obs = env.reset_done(terminated | truncated, generator)      # finished slots start afresh
    state = env.get_state(); env.set_state(state)
    env.norm                                                     # the running normaliser, or None
    env.close()
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from distillhub.envs.mujoco import RunningNorm
from distillhub.errors import DistillhubError

if TYPE_CHECKING:
    from distillhub.envs.protocols import TrainEnv

__all__ = ["AtariTrainEnv", "CartPoleTrainEnv", "MuJoCoTrainEnv", "make_train_env"]


def _seed(generator: torch.Generator) -> int:
    return int(torch.randint(0, 2**31 - 1, (1,), generator=generator))


class CartPoleTrainEnv:
    """The batched torch N-D cart-pole (which already auto-resets per slot) behind the common interface."""

    norm: RunningNorm | None = None  # raw observations

    def __init__(self, dims: int, n_envs: int) -> None:
        from distillhub.envs.cartpole import BatchedNDCartPole

        self.env = BatchedNDCartPole(dims, n_envs)

    def reset(self, generator: torch.Generator) -> torch.Tensor:
        return self.env.reset(generator)

    def step(self, actions: torch.Tensor):
        return self.env.step(actions)

    def reset_done(self, done: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        return self.env.reset_done(done, generator)

    def get_state(self) -> dict[str, Any]:
        return {"state": self.env.state.clone(), "steps": self.env.steps.clone()}

    def set_state(self, st: dict[str, Any]) -> None:
        self.env.state, self.env.steps = st["state"].clone(), st["steps"].clone()
        self.env.done.zero_()

    def close(self) -> None:
        pass


class _GymnasiumBatch:
    """``n`` gymnasium environments of ``env_id``, unwrapped (the step limit is counted by the train env,
    not by ``TimeLimit``), stepped one by one: the :class:`distillhub.envs.mjbatch.MuJoCoBatch` of the
    environments :class:`distillhub.envs.mjbatch.MjBatch` does not reproduce."""

    def __init__(self, env_id: str, n: int) -> None:
        import gymnasium as gym

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            made = [gym.make(env_id) for _ in range(n)]
        self.spec = made[0].spec
        self.envs: list[Any] = [e.unwrapped for e in made]  # each a MujocoEnv (model, data, Box action space)
        self.model = self.envs[0].model  # every env's model is an identical copy: sizes for the checkpoint
        self.datas = [e.data for e in self.envs]
        self.action_space = self.envs[0].action_space
        self.obs_dim = int(np.prod(self.envs[0].observation_space.shape))

    def reset(self, i: int, seed: int | None = None) -> np.ndarray:
        return self.envs[i].reset(seed=seed)[0]

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(self.envs)
        obs, reward, term = np.zeros((n, self.obs_dim)), np.zeros(n), np.zeros(n, dtype=bool)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for i, e in enumerate(self.envs):
                obs[i], reward[i], term[i], _, _ = e.step(actions[i])
        return obs, reward, term

    def close(self) -> None:
        for e in self.envs:
            e.close()


class MuJoCoTrainEnv:
    """``n_envs`` gymnasium MuJoCo environments stepped in turn, observations normalised by a
    *running* mean/variance (clipped to +-10) that the dataset ships frozen at the end.

    The environments are an :class:`distillhub.envs.mjbatch.MjBatch` where it reproduces gymnasium's
    environment bit for bit (``backend``: see :func:`distillhub.envs.mjbatch.choose_backend`), else
    gymnasium's own, unwrapped; the two give the same rollouts and the same checkpoints.

    A checkpoint saves each environment's integration state (``mj_getState``) *and* every
    fixed-size array of its ``mjData``: gymnasium's environments read derived quantities (body
    positions, constraint forces) that ``mj_step`` left from its last sub-step, so recomputing them
    with ``mj_forward`` on resume would change rewards and observations. Resets are seeded from
    the run's generator. Together this resumes bit for bit.
    """

    def __init__(self, env_id: str, n_envs: int, *, backend: str | None = None) -> None:
        try:
            import gymnasium  # noqa: F401
            import mujoco
        except ImportError:
            raise DistillhubError('MuJoCo needs the mujoco package: pip install "distillhub[mujoco]"') from None
        from distillhub.envs.mjbatch import MjBatch, MuJoCoBatch, choose_backend

        self._mj = mujoco
        self.backend = choose_backend(env_id, backend)
        self.sim: MuJoCoBatch = MjBatch(env_id, n_envs) if self.backend == "mjbatch" else _GymnasiumBatch(env_id, n_envs)
        spec = self.sim.spec
        if spec is None or spec.max_episode_steps is None:
            raise DistillhubError(f"`{env_id}` registers no step limit (max_episode_steps): MuJoCo training needs one")
        self.limit: int = spec.max_episode_steps
        self.n_envs = n_envs
        self.low = self.sim.action_space.low.astype(np.float64)
        self.high = self.sim.action_space.high.astype(np.float64)
        self.obs_dim = self.sim.obs_dim
        self.norm = RunningNorm(self.obs_dim)
        self.steps = np.zeros(n_envs, dtype=np.int64)
        self.raw = np.zeros((n_envs, self.obs_dim))
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION

    def _normalise(self, raw: np.ndarray, update: bool) -> torch.Tensor:
        if not update:
            frozen, self.norm.frozen = self.norm.frozen, True
            try:
                return self.norm(torch.as_tensor(raw))
            finally:
                self.norm.frozen = frozen
        return self.norm(torch.as_tensor(raw))

    def reset(self, generator: torch.Generator) -> torch.Tensor:
        for i in range(self.n_envs):
            self.raw[i] = self.sim.reset(i, seed=_seed(generator))
        self.steps[:] = 0
        return self._normalise(self.raw, update=True)

    def step(self, actions: torch.Tensor):
        a = np.clip(actions.detach().double().cpu().numpy(), self.low, self.high)
        raw, reward, term = self.sim.step(a)
        self.raw[:] = raw
        self.steps += 1
        trunc = (self.steps >= self.limit) & ~term
        obs = self._normalise(self.raw, update=True)
        return obs, torch.from_numpy(reward.astype(np.float32)), torch.from_numpy(term), torch.from_numpy(trunc)

    def reset_done(self, done: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        for i in torch.nonzero(done).flatten().tolist():
            self.raw[i] = self.sim.reset(i, seed=_seed(generator))
            self.steps[i] = 0
        return self._normalise(self.raw, update=False)

    @staticmethod
    def _arrays(data) -> dict[str, np.ndarray]:
        """``mjData``'s array fields whose size does not depend on the current contacts."""
        out = {}
        for name in dir(data):
            if name.startswith(("_", "efc_")) or name in ("contact",):
                continue
            value = getattr(data, name, None)
            if isinstance(value, np.ndarray) and value.size:
                out[name] = value
        return out

    def get_state(self) -> dict[str, Any]:
        mj = self._mj
        phys, arrays = [], []
        model = self.sim.model
        for data in self.sim.datas:
            buf = np.empty(mj.mj_stateSize(model, self._spec))
            mj.mj_getState(model, data, buf, self._spec)
            phys.append(buf)
            arrays.append({k: torch.from_numpy(v.copy()) for k, v in self._arrays(data).items()})
        return {"physics": torch.from_numpy(np.stack(phys)), "arrays": arrays, "steps": torch.from_numpy(self.steps.copy()),
                "raw": torch.from_numpy(self.raw.copy()), "norm_mean": self.norm.mean.clone(),
                "norm_var": self.norm.var.clone(), "norm_count": float(self.norm.count)}

    def set_state(self, st: dict[str, Any]) -> None:
        mj = self._mj
        for data, buf, arrays in zip(self.sim.datas, st["physics"].numpy(), st["arrays"]):
            mj.mj_setState(self.sim.model, data, np.ascontiguousarray(buf), self._spec)
            mine = self._arrays(data)
            for name, value in arrays.items():
                if name in mine and mine[name].shape == tuple(value.shape):
                    mine[name][...] = value.numpy()
        self.steps = st["steps"].numpy().copy()
        self.raw = st["raw"].numpy().copy()
        self.norm.mean, self.norm.var, self.norm.count = st["norm_mean"].clone(), st["norm_var"].clone(), st["norm_count"]

    def close(self) -> None:
        self.sim.close()


class AtariTrainEnv:
    """Atari with the paper's preprocessing for training: one gymnasium reference pipeline
    (``AtariPreprocessing`` + ``FrameStackObservation(4)`` on ``<Game>NoFrameskip-v4``, the one the
    authors used) per slot, with *continuing* episodes: a slot keeps its episode across rollouts
    and meta-epochs and restarts only when the episode ends, as PPO implementations do. Without
    that a 128-step rollout would only ever see the first seconds of a game.

    ale-py's ``AtariVectorEnv`` cannot save its emulators, so it is used for evaluation only. Here
    every slot is its own ``ALEInterface`` whose full state (emulator and its RNG,
    ``cloneState(include_rng=True)``) serialises to bytes, kept in the checkpoint as a ``uint8``
    tensor (never a pickle), together with what the wrappers hold: the no-op generator, the last two
    raw screens of the max-pool and the frame stack. ``--resume`` then continues every episode bit for
    bit. Slot ``i`` is seeded once, at the first ``reset``; later episodes follow from the emulator's
    own RNG, which the state carries. Episodes are truncated by the emulator at 108,000 frames
    (27,000 agent steps), as ``NoFrameskip-v4`` does."""

    norm: RunningNorm | None = None  # frames scaled to [0, 1], not normalised

    def __init__(self, game: str, n_envs: int, *, noop_max: int = 30) -> None:
        from distillhub.envs.atari import make_reference_env

        self.envs = [make_reference_env(game, noop_max=noop_max) for _ in range(n_envs)]
        self.n_actions = int(self.envs[0].action_space.n)
        self._obs = torch.zeros(n_envs, 4, 84, 84)

    @staticmethod
    def _pre(env):
        return env.env  # FrameStackObservation -> AtariPreprocessing

    def reset(self, generator: torch.Generator) -> torch.Tensor:
        for i, e in enumerate(self.envs):
            obs, _ = e.reset(seed=_seed(generator))
            self._obs[i] = torch.from_numpy(np.asarray(obs))
        return self._obs.clone()

    def step(self, actions: torch.Tensor):
        a = actions.reshape(-1).to(torch.int64).tolist()
        n = len(self.envs)
        final = torch.empty(n, 4, 84, 84)
        reward, term, trunc = np.zeros(n, np.float32), np.zeros(n, bool), np.zeros(n, bool)
        for i, e in enumerate(self.envs):
            obs, reward[i], term[i], trunc[i], _ = e.step(a[i])
            final[i] = torch.from_numpy(np.asarray(obs))
        self._obs = final.clone()
        term_t, trunc_t = torch.from_numpy(term), torch.from_numpy(trunc)
        return final, torch.from_numpy(reward), term_t, trunc_t & ~term_t

    def reset_done(self, done: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        for i in torch.nonzero(done).flatten().tolist():
            obs, _ = self.envs[i].reset()  # unseeded: the emulator's RNG (in the state) goes on
            self._obs[i] = torch.from_numpy(np.asarray(obs))
        return self._obs.clone()

    def get_state(self) -> dict[str, Any]:
        """Every slot's emulator (bytes as ``uint8``), no-op generator, max-pool screens and stack."""
        slots = []
        for e in self.envs:
            pre, base = self._pre(e), e.unwrapped
            ale_bytes = base.ale.cloneState(include_rng=True).serialize()
            rng = base.np_random.bit_generator.state
            slots.append({
                "ale": torch.frombuffer(bytearray(ale_bytes), dtype=torch.uint8).clone(),
                "np_rng": {"state": int(rng["state"]["state"]), "inc": int(rng["state"]["inc"]),
                           "has_uint32": int(rng["has_uint32"]), "uinteger": int(rng["uinteger"])},
                "screens": torch.from_numpy(np.stack(pre.obs_buffer).copy()),
                "lives": int(pre.lives), "game_over": bool(pre.game_over),
            })
        return {"slots": slots, "obs": self._obs.clone()}

    def set_state(self, st: dict[str, Any]) -> None:
        from collections import deque

        from ale_py import ALEState

        for i, (e, slot) in enumerate(zip(self.envs, st["slots"])):
            pre, base = self._pre(e), e.unwrapped
            base.ale.restoreState(ALEState(slot["ale"].numpy().tobytes()))
            rng = slot["np_rng"]
            base.np_random.bit_generator.state = {
                "bit_generator": "PCG64", "state": {"state": rng["state"], "inc": rng["inc"]},
                "has_uint32": rng["has_uint32"], "uinteger": rng["uinteger"]}
            for buf, saved in zip(pre.obs_buffer, slot["screens"].numpy()):
                buf[...] = saved
            pre.lives, pre.game_over = slot["lives"], slot["game_over"]
            frames = st["obs"][i].numpy()
            e.obs_queue = deque([frames[j].copy() for j in range(4)], maxlen=4)
        self._obs = st["obs"].clone()

    def close(self) -> None:
        for e in self.envs:
            e.close()


def make_train_env(task, n_envs: int) -> TrainEnv:
    """The training environment of ``task`` (a :class:`distillhub.tasks.Task`), from its family."""
    return task.impl.train_env(task, n_envs)
