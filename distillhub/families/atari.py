"""Atari (the paper's Section 5.2): ``<Game>NoFrameskip-v4`` through the paper's preprocessing, alpha_a
(the Nature CNN) learners above an optional distilled encoder of ``level`` layers."""

from __future__ import annotations

import re
from functools import cache
from typing import Any, ClassVar

from distillhub.errors import DistillhubError, InvalidDatasetError, UnknownNameError
from distillhub.families.base import TaskFamily

__all__ = ["ATARI_ACTIONS", "ATARI_PREPROCESSING", "AtariFamily", "ale_games", "atari_action_names", "atari_task", "canonical_game", "game_of",
           "n_actions_of"]

# minimal action sets of the paper's games (the authors' files are read against these); any other game
# ale-py registers a ``<Game>NoFrameskip-v4`` for has its minimal action set read off its ROM
ATARI_ACTIONS = {"Centipede": 18, "MsPacman": 9, "Pong": 6, "SpaceInvaders": 6}
ATARI_PREPROCESSING = (
    "NoFrameskip-v4 semantics, up to 30 no-ops at reset, frame skip 4 with max over the last two frames, "
    "84x84 grayscale scaled to [0, 1], 4 stacked frames; no life-loss termination, no fire-on-reset, raw score"
)
SUFFIX = "NoFrameskip-v4"
PIPELINE_NAMES = ("ale-vector", "gymnasium")
ARCHITECTURE = "nature-cnn (alpha_a)"
ATARI_SLOT_BYTES = 2_200_000
"""Measured resident memory of one evaluation episode slot: ale-py's AtariVectorEnv about 2.05 MB
(gymnasium's wrappers 0.87 MB), frames and buffers included."""


@cache
def ale_games() -> tuple[str, ...]:
    """Every game with a ``<Game>NoFrameskip-v4`` id once ale-py registers its environments with
    gymnasium (62 in ale-py 0.12); the paper's four alone where ale-py is not installed."""
    try:
        import ale_py
        import gymnasium as gym
    except ImportError:
        return tuple(ATARI_ACTIONS)
    gym.register_envs(ale_py)
    return tuple(sorted(i.removesuffix(SUFFIX) for i in gym.registry if i.endswith(SUFFIX) and "/" not in i))


def canonical_game(name: str) -> str | None:
    """The ALE game a user's spelling names, any case (``breakout``, ``SPACEINVADERS``); None if none.
    The paper's games resolve without importing ale-py."""
    key = name.lower()
    for games in (ATARI_ACTIONS, ale_games()):
        found = next((g for g in games if g.lower() == key), None)
        if found:
            return found
    return None


@cache
def n_actions_of(game: str) -> int:
    """Size of ``game``'s minimal action set (``NoFrameskip-v4``'s ``full_action_space=False``), read off
    its ROM for a game outside the paper's four."""
    if game in ATARI_ACTIONS:
        return ATARI_ACTIONS[game]
    from ale_py import ALEInterface, LoggerMode, roms

    from distillhub.envs.atari import ale_game_id

    ALEInterface.setLoggerMode(LoggerMode.Error)
    rom = roms.get_rom_path(ale_game_id(game))
    if rom is None:
        raise DistillhubError(f"ale-py here has no ROM for {game}; reinstall it: pip install -U ale-py")
    ale = ALEInterface()
    ale.loadROM(rom)
    return len(ale.getMinimalActionSet())


def atari_task(game: str, pipeline: str = "ale-vector"):
    """``pipeline`` is the preprocessing implementation a dataset was made with: ``ale-vector`` or
    ``gymnasium`` (the authors' AtariPreprocessing + FrameStackObservation); the evaluator uses it."""
    from distillhub.tasks import Task

    if game not in ATARI_ACTIONS and game not in ale_games():
        raise UnknownNameError("Atari game", game, ale_games())
    if pipeline not in PIPELINE_NAMES:
        raise InvalidDatasetError(f"card field `task.env_kwargs.pipeline` must be ale-vector or gymnasium, got {pipeline!r}",
                                  field="task.env_kwargs.pipeline")
    return Task(
        name=game.lower(), env_id=f"{game}{SUFFIX}", env_kwargs={"pipeline": pipeline}, obs_shape=(4, 84, 84),
        n_actions=n_actions_of(game), preprocessing=ATARI_PREPROCESSING, family="atari",
    )


def _is_env_id(env_id: str) -> bool:
    game = env_id.removesuffix(SUFFIX)
    return env_id.endswith(SUFFIX) and (game in ATARI_ACTIONS or game in ale_games())


def game_of(task) -> str:
    """The ALE game name of an Atari task (``Pong`` of ``PongNoFrameskip-v4``)."""
    return task.env_id.removesuffix(SUFFIX)


def atari_action_names(task) -> list[str]:
    """The game's minimal action set as ale-py names it (``NOOP``, ``FIRE``, ``UPRIGHT``...); indices
    when ale-py is not installed."""
    game = game_of(task)
    names: list[str] = []
    try:
        from ale_py import ALEInterface, LoggerMode, roms

        ALEInterface.setLoggerMode(LoggerMode.Error)
        rom = roms.get_rom_path(re.sub(r"(?<!^)(?=[A-Z])", "_", game).lower())
        if rom is not None:  # None: a game whose ROM ale-py does not ship
            ale = ALEInterface()
            ale.loadROM(rom)
            names = [a.name for a in ale.getMinimalActionSet()]
    except Exception:  # noqa: BLE001 - ale-py missing or a ROM it does not ship: fall back to indices
        names = []
    return names if len(names) == task.n_actions else [f"action {i}" for i in range(task.n_actions)]


STATE_SPREAD_STEPS = 256
"""Agent steps of random play (about 17 s of game) over which ``--x-init states`` draws its frames."""


class AtariFamily(TaskFamily):
    name = "atari"
    summary = "the paper's Atari games (<Game>NoFrameskip-v4): --game, alpha_a CNN learners, --encoder-level"
    settings_defaults: ClassVar[dict[str, Any]] = {
        "clip": 0.1, "n_envs": 8, "n_steps": 128, "minibatch": 256, "x_init": "states", "eval_every": 25,
        "eval_learners": 4, "eval_episodes": 1, "eval_max_steps": 2000, "final_learners": 8, "final_episodes": 1,
        "meta_epochs": 2000, "k": 0, "precision": "auto", "inner_lr_lr": 5e-6, "reward_clip": 1.0,
    }
    settings_skip = ("family", "dims", "env")
    quick_eval = "--agents 16 --episodes 1"
    max_encoder_level = 4
    learner_arch = "nature_cnn"
    learner_description = ARCHITECTURE
    precisions = ("float32", "bfloat16")
    pipelines = PIPELINE_NAMES
    fast_play: ClassVar[dict[str, str]] = {"pipeline": "ale-vector", "precision": "bfloat16"}

    # ------------------------------------------------------------------ tasks
    def task_for_name(self, name: str):
        game = canonical_game(name) if name == name.lower() else None  # task names are lower case: pong
        return atari_task(game) if game else None

    def task_for_env(self, env_id: str):
        if _is_env_id(env_id):
            return atari_task(env_id.removesuffix(SUFFIX))
        return None

    def task_from_card(self, d: dict[str, Any]):
        env_id = d.get("env_id")
        if not (isinstance(env_id, str) and _is_env_id(env_id)):
            return None
        return atari_task(env_id.removesuffix(SUFFIX), (d.get("env_kwargs") or {}).get("pipeline", "ale-vector"))

    def task_from_settings(self, settings):
        return atari_task(canonical_game(settings.game) or settings.game, "gymnasium")

    def settings_for_task(self, task):
        return {"game": game_of(task)}

    def known_names(self) -> list[str]:
        return [g.lower() for g in ale_games()]

    def known_env_ids(self) -> list[str]:
        # the paper's four: an unknown --env lists ids of every family, and 62 Atari ones would bury the rest
        return [f"{g}{SUFFIX}" for g in ATARI_ACTIONS]

    def dataset_name(self, settings, task) -> str:
        level = f"-l{settings.encoder_level}" if settings.encoder_level else ""
        return f"{task.name}-k{settings.k}{level}"

    def with_pipeline(self, task, pipeline: str):
        """The same game played through another preprocessing ``pipeline``."""
        return atari_task(game_of(task), pipeline)

    # ------------------------------------------------------------------ environments
    def eval_env(self, task, batch_shape, *, device="cpu", max_steps=None, norm=None):
        from distillhub.envs.atari import BatchedAtari

        return BatchedAtari(game_of(task), batch_shape, device=device, pipeline=task.env_kwargs.get("pipeline", "ale-vector"),
                            **({"max_steps": max_steps} if max_steps else {}))

    def train_env(self, task, n_envs: int):
        from distillhub.envs.training import AtariTrainEnv

        return AtariTrainEnv(game_of(task), n_envs)

    def initial_states(self, task, env, k, n_envs, g):
        """``k`` frames for ``--x-init states`` spread over the first ``STATE_SPREAD_STEPS`` agent steps of
        uniform random play, instance ``j`` from slot ``j % n_envs``. Reset frames alone would be ``k``
        copies of the game's opening screen: equal inputs get equal gradients, so with equal (zero) labels
        they stay copies and the dataset acts as one instance, a held button."""
        import torch

        env.reset(g)
        at = [max(1, round((j + 1) * STATE_SPREAD_STEPS / k)) for j in range(k)]  # instance j's step, evenly spaced
        states = torch.empty(k, *task.obs_shape)
        for t in range(1, STATE_SPREAD_STEPS + 1):
            obs, _, term, trunc = env.step(torch.randint(0, task.n_actions, (n_envs,), generator=g))
            for j in (j for j in range(k) if at[j] == t):
                states[j] = obs[j % n_envs]
            env.reset_done(term | trunc, g)
        return states

    def slot_bytes(self, task, width: int, has_learners: bool) -> float:
        from distillhub.learners.cost import CNN_ACTIVATIONS

        return ATARI_SLOT_BYTES + 4 * (3 * CNN_ACTIVATIONS + 8 * task.n_actions) * has_learners

    def learner_cost(self, task, specs, level: int):
        from distillhub.learners.cost import CNN_ACTIVATIONS, cnn_params

        return cnn_params(level, task.n_actions), 0, CNN_ACTIVATIONS + task.n_actions

    # ------------------------------------------------------------------ learners
    def policy_learner(self, task, level: int = 0):
        from distillhub.policies import CNNLearner

        return CNNLearner(task, level)

    def critic(self, task, g):
        from distillhub.policies import NatureCNN

        return NatureCNN(1, g)

    def learner_batch(self, dataset, specs, generator, device):
        from distillhub.learners.cnn import CNNBatch, encoder_keys

        level = int(dataset.card.meta["encoder"].get("level") or 0)
        if any(s.family != "nature_cnn" and (s.L != 2 or s.h != 64 or s.act != "tanh") for s in specs):
            raise DistillhubError("on Atari the learner is alpha_a (the Nature CNN): use lambda, ortho-1, xe or xe-1, "
                                  "or a variant such as `nature_cnn(act=elu,init=kaiming)`")
        acts = {s.act for s in specs if s.family == "nature_cnn"} | ({"relu"} if any(s.family == "mlp" for s in specs) else set())
        if len(acts) > 1:
            raise DistillhubError("these Atari learners mix activations; evaluate one activation per cell")
        missing = [k for k in encoder_keys(level) if k not in dataset.extras]
        if missing:
            raise DistillhubError(f"dataset `{dataset.name}` has encoder level {level} but lacks tensor(s) {', '.join(missing)}")
        enc = {k: dataset.extras[k] for k in encoder_keys(level)}
        return CNNBatch.init(list(specs), dataset.task.n_actions, generator, level=level, encoder=enc, device=device)

    def policy_copies(self, spec, params, n_copies: int):
        """``n_copies`` of one alpha_a policy as a batch the evaluator plays (PPO's evaluation)."""
        from distillhub.learners.cnn import CNNBatch

        return CNNBatch([spec] * n_copies, params, 0, {}).forward

    # ------------------------------------------------------------------ datasets
    def check_encoder(self, ds, where: str) -> None:
        from distillhub.learners.cnn import N_LAYERS, encoder_keys, layer_shapes

        task = ds.task
        level = (ds.card.meta.get("encoder") or {}).get("level") or 0
        encoder = sorted(k for k in ds.extras if k.startswith("encoder."))
        if not 0 <= level < N_LAYERS:
            raise InvalidDatasetError(f"{where}: encoder level {level} is outside 0..{N_LAYERS - 1} for alpha_a",
                                      field="encoder.level")
        want = encoder_keys(level)
        odd = sorted(set(encoder) - set(want))
        if odd:
            raise InvalidDatasetError(f"{where}: tensor `{odd[0]}` is not part of an encoder of level {level} "
                                      f"(which holds {', '.join(want) or 'no tensors'})", field=odd[0])
        missing = [k for k in want if k not in ds.extras]
        if missing:
            raise InvalidDatasetError(f"{where}: encoder level {level} needs tensor `{missing[0]}`", field=missing[0])
        shapes = layer_shapes(task.n_actions)
        for i in range(level):
            for key, shape in zip(encoder_keys(i + 1)[-2:], (shapes[i][1], shapes[i][1][:1])):
                if tuple(ds.extras[key].shape) != tuple(shape):
                    raise InvalidDatasetError(f"{where}: `{key}` has shape {list(ds.extras[key].shape)}, but alpha_a's "
                                              f"layer {i} needs {list(shape)}", field=key)

    def card_meta(self, meta: dict[str, Any], extras: dict[str, Any]) -> None:
        layers = {k.split(".")[1] for k in extras or {} if k.startswith("encoder.")}
        if layers:  # the encoder's tensors say its level
            meta["encoder"] = self.encoder_block(len(layers))

    def encoder_block(self, level: int) -> dict[str, Any]:
        return {"level": level, "architecture": ARCHITECTURE, "frozen_at_evaluation": True}

    # ------------------------------------------------------------------ the authors' files
    def infer_legacy_task(self, x, y, hint, where):
        if not (x.dim() == 4 and tuple(x.shape[1:]) == (4, 84, 84) and y.dim() == 2):
            return None
        games = [g for g, n in ATARI_ACTIONS.items() if n == y.shape[1]]
        # the authors made their datasets with gymnasium's AtariPreprocessing + FrameStackObservation
        if hint in games:
            return atari_task(hint, "gymnasium")
        if len(games) == 1:
            return atari_task(games[0], "gymnasium")
        raise InvalidDatasetError(f"{where}: {y.shape[1]} actions fit {', '.join(games) or 'no known game'}; "
                                  "pass the task explicitly (--task spaceinvaders)", field="y")

    def legacy_card(self) -> dict[str, Any]:
        return {"distribution": "alpha_a", "learner_spec": ARCHITECTURE, "provenance": {}}

    # ------------------------------------------------------------------ pictures
    def figure(self, ds, max_instances):
        from distillhub.plots.datasets import atari_figure

        return atari_figure(ds, max_instances or 6, atari_action_names(ds.task))
