"""Atari with the paper's preprocessing, batched through ale-py's ``AtariVectorEnv`` (C++ threads).

Settings (docs/protocol.md#environments): ``NoFrameskip-v4`` semantics (no sticky actions, minimal action set),
up to 30 random no-ops at reset, frame skip 4 with a max over the last two frames, 84x84
grayscale scaled to [0, 1], 4 stacked frames; no life-loss termination, no fire-on-reset, no
reward clipping (the score is the raw game score).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from distillhub.envs.vector import EpisodeBatch
from distillhub.errors import DistillhubError

__all__ = ["PAPER_SETTINGS", "PIPELINES", "BatchedAtari", "EmulatorPart", "ale_game_id", "make_reference_env", "quiet_ale"]

PIPELINES = {
    "ale-vector": "ale-py AtariVectorEnv (C++ threads) with the paper's settings",
    "gymnasium": "gymnasium AtariPreprocessing(scale_obs=True) + FrameStackObservation(4) on <Game>NoFrameskip-v4",
}


def make_reference_env(game: str, *, noop_max: int = 30):
    """The reference pipeline: gymnasium's ``AtariPreprocessing`` + ``FrameStackObservation(4)`` on
    ``<Game>NoFrameskip-v4`` (zero-padded frame stack at reset, unlike ale-py's repeat-padding)."""
    try:
        import ale_py
        import gymnasium as gym
        from gymnasium.wrappers import AtariPreprocessing, FrameStackObservation
    except ImportError:
        raise DistillhubError('Atari needs ale-py and opencv: pip install "distillhub[atari]"') from None
    gym.register_envs(ale_py)
    quiet_ale()
    env = gym.make(f"{game}NoFrameskip-v4")
    env = AtariPreprocessing(env, noop_max=noop_max, frame_skip=4, screen_size=84, grayscale_obs=True,
                             scale_obs=True, terminal_on_life_loss=False)
    return FrameStackObservation(env, 4)

def quiet_ale() -> None:
    """Keep ALE's banner ("A.L.E: Arcade Learning Environment ... [Powered by Stella]") and its info lines off
    stderr: only its errors are printed. Called before every emulator is made."""
    from ale_py import ALEInterface, LoggerMode

    ALEInterface.setLoggerMode(LoggerMode.Error)


PAPER_SETTINGS: dict[str, Any] = {
    "frameskip": 4, "maxpool": True, "noop_max": 30, "img_height": 84, "img_width": 84, "grayscale": True,
    "stack_num": 4, "repeat_action_probability": 0.0, "full_action_space": False, "episodic_life": False,
    "reward_clipping": False, "use_fire_reset": False,
}


def ale_game_id(game: str) -> str:
    """``SpaceInvaders`` -> ``space_invaders`` (ale-py's ROM id)."""
    out = "".join("_" + c.lower() if c.isupper() else c for c in game).lstrip("_")
    return {"ms_pacman": "ms_pacman"}.get(out, out)


@dataclass(frozen=True, eq=False)
class EmulatorPart:
    """One of the two groups of emulators of a ``BatchedAtari``, stepped on its own: the slots
    ``index`` (slices into the batch shape, so a ``shape`` block), split along ``axis`` (0: a block of
    policies, 1: a block of the episodes of every policy), ``slots`` their row-major numbers."""

    index: tuple[slice, ...]
    axis: int
    shape: tuple[int, ...]
    slots: np.ndarray
    env: Any


class BatchedAtari(EpisodeBatch):
    """``batch_shape`` Atari episodes (one per emulator) advanced together, through ale-py's
    ``AtariVectorEnv`` (``pipeline="ale-vector"``) or gymnasium's reference wrappers
    (``pipeline="gymnasium"``); ``max_steps`` counts agent steps.

    With ``ale-vector`` the emulators are two ``AtariVectorEnv``, ``parts`` (halves of the policies
    when there is one episode per policy, else halves of every policy's episodes), which ``send`` /
    ``recv`` step one at a time: the C++ threads step a part between its ``send`` and its ``recv``,
    so a rollout can compute one half's actions while the other half's emulators run
    (``run_episodes`` does). Slot ``s`` (row-major) is seeded ``seed + s``, as in one vector env
    over all slots, so the split changes no result. Each part has ``num_threads`` C++ threads
    (default: the cores shared between the parts; one each on 2 cores, where more made the pipelined
    play slower). With ``gymnasium`` there is one part, one
    ``SyncVectorEnv`` that steps in ``recv``: its Python wrappers hold the GIL, so a second part
    stepped in a second thread would not run alongside the first one's CNN (measured slower)."""

    parts: list[EmulatorPart]

    def __init__(self, game: str, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int = 27_000,
                 num_threads: int = 0, noop_max: int = 30, pipeline: str = "ale-vector") -> None:
        if pipeline not in PIPELINES:
            raise DistillhubError(f"unknown Atari pipeline `{pipeline}`; known: {', '.join(PIPELINES)}")
        super().__init__(batch_shape, device=device, max_steps=max_steps)
        self.pipeline = pipeline
        self._obs: torch.Tensor | None = None  # the parts' observations joined, once asked for
        if pipeline == "gymnasium":
            import gymnasium as gym

            def make(k: int):
                return gym.vector.SyncVectorEnv([lambda: make_reference_env(game, noop_max=noop_max)] * k)
        else:
            try:
                from ale_py.vector_env import AtariVectorEnv
            except ImportError:
                raise DistillhubError('Atari needs ale-py: pip install "distillhub[atari]"') from None
            settings = {**PAPER_SETTINGS, "noop_max": noop_max}
            quiet_ale()

            def make(k: int):
                return AtariVectorEnv(ale_game_id(game), k, num_threads=num_threads or threads,
                                      max_num_frames_per_episode=max_steps * 4 + 4 * noop_max + 8, **settings)
        slots = np.arange(self.n_envs).reshape(self.batch_shape)
        groups = _halves(self.batch_shape) if pipeline == "ale-vector" else [(tuple(slice(None) for _ in slots.shape), 0)]
        threads = max(1, (os.cpu_count() or 1) // len(groups))  # ale-vector's default: the cores shared by the parts
        self.parts = [EmulatorPart(index, axis, slots[index].shape, slots[index].reshape(-1), make(slots[index].size))
                      for index, axis in groups]
        self.env = self.parts[0].env
        self.n_actions = int(self.env.single_action_space.n)
        self._part_obs: list[torch.Tensor | None] = [None] * len(self.parts)
        self._actions: list[np.ndarray | None] = [None] * len(self.parts)  # gymnasium: sent, not yet stepped

    def _to_obs(self, raw: np.ndarray, shape: tuple[int, ...]) -> torch.Tensor:
        t = torch.from_numpy(np.asarray(raw)).to(self.device).reshape(*shape, 4, 84, 84)
        return t if self.pipeline == "gymnasium" else t.float().div_(255.0)  # gymnasium's frames are scaled already

    def _to_actions(self, actions: torch.Tensor) -> np.ndarray:
        return actions.reshape(-1).to("cpu", torch.int64).numpy().astype(np.int32)

    def observation(self) -> torch.Tensor:
        if self._obs is None:
            parts = [self._observed(k) for k in range(len(self.parts))]
            self._obs = parts[0] if len(parts) == 1 else torch.cat(parts, dim=self.parts[0].axis)
        return self._obs

    def part_observation(self, part: EmulatorPart) -> torch.Tensor:
        """The latest observations of ``part``'s slots, ``[*part.shape, 4, 84, 84]``."""
        return self._observed(self.parts.index(part))

    def _observed(self, k: int) -> torch.Tensor:
        obs = self._part_obs[k]
        if obs is None:
            raise RuntimeError("BatchedAtari: observations asked for before reset()")
        return obs

    def reset(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Reset every slot (seeded from ``generator``). ale-vector's parts reset at once, one Python
        thread each (its C++ reset releases the GIL; a reset costs about as much as 500 steps)."""
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator)) if generator is not None else None

        def reset_part(k: int) -> None:
            part = self.parts[k]
            part_seed = None if seed is None else (seed + part.slots if self.pipeline == "ale-vector" else
                                                   [seed + int(s) for s in part.slots])
            raw, _ = part.env.reset(seed=part_seed)
            self._part_obs[k] = self._to_obs(raw, part.shape)

        if self.pipeline == "ale-vector" and len(self.parts) > 1:
            with ThreadPoolExecutor(len(self.parts)) as pool:
                list(pool.map(reset_part, range(len(self.parts))))
        else:
            for k in range(len(self.parts)):
                reset_part(k)
        self.done.zero_()
        self.steps.zero_()
        self._obs = None
        return self.observation()

    def send(self, part: EmulatorPart, actions: torch.Tensor) -> None:
        """Start one agent step of ``part``'s emulators (``actions`` shaped like the part)."""
        if self.pipeline == "ale-vector":
            part.env.send(self._to_actions(actions))  # returns at once; the C++ threads step
        else:
            self._actions[self.parts.index(part)] = self._to_actions(actions)

    def recv(self, part: EmulatorPart):
        """Wait for ``part``'s step and account it as ``step`` does; returns that part's
        ``(obs, reward, terminated, truncated)``. Two threads may ``recv`` two parts at once."""
        k = self.parts.index(part)
        if self.pipeline == "ale-vector":
            raw, reward, term, trunc, _ = part.env.recv()
        else:
            raw, reward, term, trunc, _ = part.env.step(self._actions[k])
            self._actions[k] = None
        running = ~self.done[part.index]
        reward = torch.from_numpy(np.asarray(reward, np.float32)).to(self.device).reshape(part.shape)
        term = torch.from_numpy(np.asarray(term, bool)).to(self.device).reshape(part.shape) & running
        steps = self.steps[part.index] + running.long()
        trunc = torch.from_numpy(np.asarray(trunc, bool)).to(self.device).reshape(part.shape)
        if self.max_steps:
            trunc = trunc | (steps >= self.max_steps)
        trunc = trunc & running & ~term
        self.steps[part.index] = steps  # in place: the parts are disjoint
        self.done[part.index] = ~running | term | trunc
        self._part_obs[k] = self._to_obs(raw, part.shape)
        self._obs = None
        return self._part_obs[k], torch.where(running, reward, 0.0), term, trunc

    def step(self, actions: torch.Tensor):
        """Returns ``(obs, reward, terminated, truncated)``; finished slots get reward 0."""
        actions = actions.reshape(self.batch_shape)
        for part in self.parts:
            self.send(part, actions[part.index])
        out = [self.recv(part)[1:] for part in self.parts]
        if len(out) == 1:
            return self.observation(), *out[0]
        reward, term, trunc = (torch.cat(x, dim=self.parts[0].axis) for x in zip(*out))
        return self.observation(), reward, term, trunc

    def close(self) -> None:
        for part in self.parts:
            part.env.close()


def _halves(batch_shape: tuple[int, ...]) -> list[tuple[tuple[slice, ...], int]]:
    """The two emulator groups: halves of the episodes of every policy (``[n, m]`` with ``m > 1``),
    else halves of the policies; one group for a single slot."""
    axis = 1 if len(batch_shape) > 1 and batch_shape[1] > 1 else 0
    size, cut = batch_shape[axis], (batch_shape[axis] + 1) // 2
    bounds = [(0, cut), (cut, size)] if size > 1 else [(0, size)]
    return [(tuple(slice(lo, hi) if a == axis else slice(None) for a in range(len(batch_shape))), axis)
            for lo, hi in bounds]
