"""Atari with the paper's preprocessing, batched through ale-py's ``AtariVectorEnv`` (C++ threads).

Settings (SPEC section 2): ``NoFrameskip-v4`` semantics (no sticky actions, minimal action set),
up to 30 random no-ops at reset, frame skip 4 with a max over the last two frames, 84x84
grayscale scaled to [0, 1], 4 stacked frames; no life-loss termination, no fire-on-reset, no
reward clipping (the score is the raw game score).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from distillhub.envs.vector import VectorEpisodes
from distillhub.errors import DistillhubError

__all__ = ["BatchedAtari", "PAPER_SETTINGS", "ale_game_id", "make_reference_env", "PIPELINES"]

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
    env = gym.make(f"{game}NoFrameskip-v4")
    env = AtariPreprocessing(env, noop_max=noop_max, frame_skip=4, screen_size=84, grayscale_obs=True,
                             scale_obs=True, terminal_on_life_loss=False)
    return FrameStackObservation(env, 4)

PAPER_SETTINGS: dict[str, Any] = {
    "frameskip": 4, "maxpool": True, "noop_max": 30, "img_height": 84, "img_width": 84, "grayscale": True,
    "stack_num": 4, "repeat_action_probability": 0.0, "full_action_space": False, "episodic_life": False,
    "reward_clipping": False, "use_fire_reset": False,
}


def ale_game_id(game: str) -> str:
    """``SpaceInvaders`` -> ``space_invaders`` (ale-py's ROM id)."""
    out = "".join("_" + c.lower() if c.isupper() else c for c in game).lstrip("_")
    return {"ms_pacman": "ms_pacman"}.get(out, out)


class BatchedAtari(VectorEpisodes):
    """``batch_shape`` Atari episodes (one per emulator) advanced together, through ale-py's
    ``AtariVectorEnv`` (``pipeline="ale-vector"``) or gymnasium's reference wrappers
    (``pipeline="gymnasium"``); ``max_steps`` counts agent steps."""

    def __init__(self, game: str, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int = 27_000,
                 num_threads: int = 0, noop_max: int = 30, pipeline: str = "ale-vector") -> None:
        if pipeline not in PIPELINES:
            raise DistillhubError(f"unknown Atari pipeline `{pipeline}`; known: {', '.join(PIPELINES)}")
        super().__init__(batch_shape, device=device, max_steps=max_steps)
        self.pipeline = pipeline
        if pipeline == "gymnasium":
            import gymnasium as gym

            self.env = gym.vector.SyncVectorEnv([lambda: make_reference_env(game, noop_max=noop_max)] * self.n_envs)
        else:
            try:
                from ale_py.vector_env import AtariVectorEnv
            except ImportError:
                raise DistillhubError('Atari needs ale-py: pip install "distillhub[atari]"') from None
            settings = {**PAPER_SETTINGS, "noop_max": noop_max}
            self.env = AtariVectorEnv(ale_game_id(game), self.n_envs, num_threads=num_threads,
                                      max_num_frames_per_episode=max_steps * 4 + 4 * noop_max + 8, **settings)
        self.n_actions = int(self.env.single_action_space.n)

    def _to_obs(self, raw: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.asarray(raw)).to(self.device).reshape(*self.batch_shape, 4, 84, 84)
        return t if self.pipeline == "gymnasium" else t.float().div_(255.0)  # gymnasium's frames are scaled already

    def _to_actions(self, actions: torch.Tensor) -> np.ndarray:
        return actions.reshape(-1).to("cpu", torch.int64).numpy().astype(np.int32)
