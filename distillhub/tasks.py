"""Tasks and the registry of task families, together (as gymnasium keeps ``EnvSpec`` beside its registry).

A :class:`Task` is what a dataset is for, as data that a card stores and reads back; its family
(``task.impl``) is the plug-in that knows how to run it. distillhub ships four families: ``cartpole``
(N-D cart-pole), ``atari`` (ALE games), ``mujoco`` (gymnasium's MuJoCo tasks) and ``gym`` (any registered
gymnasium environment with a ``Box`` observation and a ``Discrete`` or ``Box`` action space). Another package
adds one by subclassing :class:`distillhub.families.TaskFamily` and declaring an entry point in the
``distillhub.families`` group::

    [project.entry-points."distillhub.families"]
    minatar = "my_package.minatar:MinAtarFamily"

or, at run time, with :func:`register_family`. Lookups by task name, environment id or card try the
built-in families first, then the others in the order they registered. The families are loaded by name on
first use, so this module imports none of them (they import it).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

from distillhub.errors import DistillhubError, InvalidDatasetError, UnknownNameError

if TYPE_CHECKING:
    from collections.abc import Callable

    import torch

__all__ = ["ENTRY_POINT_GROUP", "Task", "families", "first", "get_family", "parse_task", "register_family",
           "task_for_env", "task_from_dict"]

ENTRY_POINT_GROUP = "distillhub.families"
_BUILTIN = {
    "cartpole": "distillhub.families.cartpole:CartPoleFamily",
    "atari": "distillhub.families.atari:AtariFamily",
    "mujoco": "distillhub.families.mujoco:MuJoCoFamily",
    "gym": "distillhub.families.gym:GymFamily",  # last: it claims any gymnasium id the others do not
}
_REGISTRY: dict[str, TaskFamilyBase] = {}
_loaded = False

@dataclass(frozen=True)
class Task:
    """An environment plus the exact input space the learner sees.

    ``name`` is the short registry name (``cartpole-2d``); ``env_id`` and ``env_kwargs`` make it with
    ``gymnasium.make``; ``obs_shape`` and ``n_actions`` are the learner's input and output sizes;
    ``family`` names the :class:`~distillhub.families.TaskFamily` that knows how to run it (``task.impl``).
    """

    name: str
    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    obs_shape: tuple[int, ...] = ()
    action_space: str = "discrete"
    n_actions: int = 0
    preprocessing: str = "none"
    max_return: float | None = None
    family: str = ""

    def __post_init__(self) -> None:
        if not self.family:
            raise InvalidDatasetError(f"task {self.name}: name its family (cartpole, atari, mujoco, gym, ...)",
                                      field="task.family")

    @property
    def k_min(self) -> int:
        """Fewest instances that can separate the actions: ceil(c / 2) + 1 (1 for continuous actions)."""
        return math.ceil(self.n_actions / 2) + 1 if self.action_space == "discrete" else 1

    @property
    def obs_dim(self) -> int:
        return math.prod(self.obs_shape)

    @property
    def impl(self) -> TaskFamilyBase:
        """The task's family: what builds its environments, learners and critic."""
        return get_family(self.family)

    @property
    def label(self) -> str:
        """How messages name the environment: its gymnasium id (``Hopper-v4``, whose version decides the
        observation), or for N-D cart-pole, whose id needs ``dims``, the short name (``cartpole-2d``)."""
        return self.impl.label(self)

    def batched_env(self, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int | None = None, norm=None):
        """A batched implementation of this task's environment (one episode per slot)."""
        return self.impl.eval_env(self, batch_shape, device=device, max_steps=max_steps, norm=norm)

    def to_dict(self) -> dict[str, Any]:
        space = {"type": self.action_space, "n": self.n_actions} if self.action_space == "discrete" else {
            "type": self.action_space, "shape": [self.n_actions]}
        return {
            "name": self.name,
            "family": self.family,
            "env_id": self.env_id,
            "env_kwargs": dict(self.env_kwargs),
            "preprocessing": self.preprocessing,
            "observation_shape": list(self.obs_shape),
            "action_space": space,
        }


class TaskFamilyBase:
    """The interface of a task family: everything distillhub needs to know about one kind of environment.

    A family (N-D cart-pole, Atari, MuJoCo, any gymnasium environment) parses and describes its tasks,
    builds their batched evaluation environment and their training environment, names the learner, the
    critic and the random agent, imports the authors' files of its kind, checks a dataset's extra tensors,
    and draws a dataset. The rest of distillhub asks a task's family (``task.impl``) instead of testing
    which family it is. Importing a family module imports neither torch nor an emulator: each method
    imports what it uses. Families subclass :class:`distillhub.families.TaskFamily`, which adds the MLP
    policy and critic of PPMO and PPO to these defaults (a family of MLP learners on flat observations
    with no encoder, no observation normalisation and float32 play)."""

    name: ClassVar[str]
    """The family's name: the CLI's positional argument (``distillhub distill <name>``) and ``task.family``."""
    summary: ClassVar[str] = ""
    """One line for ``--help``."""
    settings_defaults: ClassVar[dict[str, Any]] = {}
    """Defaults of the run settings that differ from the settings' own for this family."""
    settings_skip: ClassVar[tuple[str, ...]] = ()
    """Run settings that mean nothing for this family (hidden from its ``--help``)."""
    max_encoder_level: ClassVar[int] = 0
    """Layers of the learner that a dataset may distil as an encoder (0: none; 4 on Atari's alpha_a)."""
    learner_arch: ClassVar[str] = "mlp"
    """The learner architecture family its learners are (``mlp`` or ``nature_cnn``)."""
    learner_description: ClassVar[str] = ""
    """The learner spec a distilled dataset's card records when the family's learners have one fixed
    architecture (Atari's alpha_a); empty: the spec the learner distribution samples."""
    precisions: ClassVar[tuple[str, ...]] = ("float32",)
    """The dtypes its learners may play in."""
    pipelines: ClassVar[tuple[str, ...]] = ()
    """Preprocessing implementations a dataset of this family may be played through (``--pipeline``)."""
    fast_play: ClassVar[dict[str, str]] = {}
    """Evaluator settings for PPMO's periodic model selection, where speed matters more than matching the
    card's pipeline exactly (Atari: ale-py's C++ emulators in bfloat16)."""
    batched_ppo: ClassVar[bool] = False
    """Whether :mod:`distillhub.fidelity.ppo` can train many policies of this family at once (its ground truth)."""
    normalises_observations: ClassVar[bool] = False
    quick_eval: ClassVar[str] = ""
    """Extra ``distillhub eval`` options a card's "Use" section suggests where the default 100 learners x
    100 episodes takes too long (Atari: ``--agents 16 --episodes 1``, about 90 s on a 2-core CPU)."""
    """Whether learners see observations normalised by a running mean/variance (``obs_mean``/``obs_var``)."""

    # ------------------------------------------------------------------ tasks
    def task_for_name(self, name: str) -> Task | None:
        """The task of a short name (``cartpole-2d``, ``hopper``), or None if it is not this family's."""
        return None

    def task_for_env(self, env_id: str) -> Task | None:
        """The task of a gymnasium id (``Hopper-v4``), or None if it is not this family's."""
        return None

    def task_from_card(self, d: dict[str, Any]) -> Task | None:
        """The task a card's ``task`` mapping describes, or None if it is not this family's."""
        env_id = d.get("env_id")
        return self.task_for_env(env_id) if isinstance(env_id, str) else None

    def task_from_settings(self, settings) -> Task:
        """The task a run's settings name (``dims`` / ``game`` / ``env``)."""
        raise NotImplementedError

    def settings_for_task(self, task: Task) -> dict[str, Any]:
        """The run settings that name ``task`` (the inverse of :meth:`task_from_settings`): ``env`` by default."""
        return {"env": task.env_id}

    def known_names(self) -> list[str]:
        """Short task names for did-you-mean suggestions."""
        return []

    def known_env_ids(self) -> list[str]:
        return []

    def label(self, task: Task) -> str:
        """How messages name the environment: its gymnasium id."""
        return task.env_id

    def other_version(self, own: Task, other: Task) -> str | None:
        """Why ``other`` is another version of ``own``'s environment whose learners cannot play there
        (a phrase for the error), or None if it is simply another task."""
        return None

    def with_pipeline(self, task: Task, pipeline: str) -> Task:
        """The same task played through another preprocessing ``pipeline`` (one of :attr:`pipelines`)."""
        raise NotImplementedError(f"{self.name} tasks have one preprocessing pipeline")

    def encoder_block(self, level: int) -> dict[str, Any]:
        """The card's ``encoder`` mapping of a dataset with an encoder of ``level`` layers."""
        raise NotImplementedError(f"{self.name} learners have no encoder")

    def dataset_name(self, settings, task: Task) -> str:
        """The default name of a dataset a run distils."""
        return f"{task.name}-k{settings.k}"

    # ------------------------------------------------------------------ environments
    def eval_env(self, task: Task, batch_shape: tuple[int, ...] | int, *, device="cpu", max_steps: int | None = None,
                 norm=None):
        """A batched environment with one episode per slot (see :mod:`distillhub.envs.vector`)."""
        raise NotImplementedError

    def train_env(self, task: Task, n_envs: int):
        """``n_envs`` auto-resetting environments whose state checkpoints (see :mod:`distillhub.envs.training`)."""
        raise NotImplementedError

    def random_sample(self, task: Task, device) -> Callable[[torch.Tensor, torch.Generator], torch.Tensor] | None:
        """The random agent's action sampler ``sample(zeros [n, m, A], generator)``, or None for uniform
        categorical actions (the evaluator's default sampler on all-zero logits)."""
        return None

    def slot_bytes(self, task: Task, width: int, has_learners: bool) -> float:
        """Bytes one episode slot of the evaluator holds (environment, observation, activations); by default
        a gymnasium classic-control environment in a SyncVectorEnv (measured: under 20 kB)."""
        d, a = task.obs_dim, task.n_actions
        return 20_000 + 8 * d + 4 * (3 * width + 8 * a + 2 * d)

    def learner_cost(self, task: Task, specs, level: int) -> tuple[float, int, int]:
        """``(parameters, widest hidden layer, activations per instance)`` of the largest learner in ``specs``,
        by arithmetic (a spec may ask for h = 10^9: the estimate must not build it)."""
        from distillhub.learners.cost import mlp_params

        d, a = task.obs_dim, task.n_actions
        shapes = {(s.L, s.h) for s in specs}
        params = max(mlp_params(L, h, d, a) for L, h in shapes)
        width = max(h for L, h in shapes if L > 0) if any(L > 0 for L, _ in shapes) else 0
        return params, width, max(L * h for L, h in shapes) + a

    # ------------------------------------------------------------------ learners
    def policy_learner(self, task: Task, level: int = 0):
        """How PPMO and PPO sample, train and run this family's learners (:mod:`distillhub.policies`)."""
        raise NotImplementedError(f"task family `{self.name}` names no PPMO/PPO learner")

    def critic(self, task: Task, g: torch.Generator):
        """The separate value network of PPMO and PPO."""
        raise NotImplementedError(f"task family `{self.name}` names no critic")

    def learner_batch(self, dataset, specs, generator, device):
        """The evaluator's stack of freshly initialised learners for ``dataset``."""
        from distillhub.learners.stack import LearnerBatch

        task = dataset.task
        return LearnerBatch.init(specs, task.obs_dim, task.n_actions, generator, device=device)

    def policy_copies(self, spec, params, n_copies: int):
        """``n_copies`` of one policy (``params`` stacked along a leading axis of ``n_copies``) as the
        ``obs -> logits`` function the evaluator plays (PPO's evaluation)."""
        from distillhub.learners.stack import mlp_forward

        return lambda obs: mlp_forward(params, obs, spec.act)

    def initial_states(self, task: Task, env, k: int, n_envs: int, g: torch.Generator) -> torch.Tensor:
        """``k`` real states for ``--x-init states``, from the run's training ``env``."""
        import torch

        states = env.reset(g)
        zero = torch.zeros((n_envs, task.n_actions) if task.action_space == "continuous" else n_envs,
                           dtype=torch.float32 if task.action_space == "continuous" else torch.long)
        while states.shape[0] < k:  # more instances than environments: take later states too
            states = torch.cat([states, env.step(zero)[0]])
        return states[:k].clone()

    # ------------------------------------------------------------------ datasets
    def check_extras(self, ds, where: str) -> None:
        """Refuse tensors or card fields that do not belong to this family's datasets: the encoder
        (:meth:`check_encoder`) and observation statistics where observations are not normalised."""
        from distillhub.errors import InvalidDatasetError

        self.check_encoder(ds, where)
        if not self.normalises_observations:
            for key in ("obs_mean", "obs_var"):
                if key in ds.extras:
                    raise InvalidDatasetError(f"{where}: tensor `{key}` holds MuJoCo observation statistics, but "
                                              f"{ds.task.label} observations are not normalised", field=key)

    def check_encoder(self, ds, where: str) -> None:
        """Refuse an encoder: this family's learners have none (Atari's checks the level's layers instead)."""
        from distillhub.errors import InvalidDatasetError

        task, meta = ds.task, ds.card.meta
        level = (meta.get("encoder") or {}).get("level") or 0
        encoder = sorted(k for k in ds.extras if k.startswith("encoder."))
        if level:
            raise InvalidDatasetError(f"{where}: card field `encoder.level` is {level}, but {task.label} learners are "
                                      "MLPs with no encoder: encoder levels are for Atari's alpha_a", field="encoder.level")
        if encoder:
            raise InvalidDatasetError(f"{where}: tensor `{encoder[0]}` is an encoder weight, but {task.label} "
                                      "learners have no encoder", field=encoder[0])

    def size_hint(self, task: Task, n: int) -> str:
        """For an observation size ``n`` that does not fit ``task``: a hint naming what does, or ''."""
        return ""

    def card_meta(self, meta: dict[str, Any], extras: dict[str, Any]) -> None:
        """Fill family-specific fields of a new dataset's card ``meta`` (Atari's encoder block) from its tensors."""

    # ------------------------------------------------------------------ the authors' files
    def infer_legacy_task(self, x: torch.Tensor, y: torch.Tensor, hint: str | None, where: str) -> Task | None:
        """The task an authors' file of this family holds, from its tensors' shapes (and the game name in
        its upstream path), or None if the shapes are not this family's; ``where`` starts an error's line."""
        return None

    def legacy_card(self) -> dict[str, Any]:
        """Card fields of an imported authors' file: ``distribution``, ``learner_spec``, provenance notes."""
        return {"distribution": "lambda", "learner_spec": None, "provenance": {}}

    # ------------------------------------------------------------------ pictures
    def figure(self, ds, max_instances: int | None):
        """A matplotlib figure of the dataset (see :func:`distillhub.plots.dataset_figure`)."""
        from distillhub.plots import flat_figure

        return flat_figure(ds, max_instances or 32)


def parse_task(name: str) -> Task:
    """Resolve a short task name such as ``cartpole-3d``, ``pong``, ``hopper-v5`` or ``acrobot``."""
    task = first("task_for_name", name)
    if task is None:
        raise UnknownNameError("task", name, [n for fam in families() for n in fam.known_names()])
    return task


def task_for_env(env_id: str) -> Task:
    """The task of a gymnasium id (``Hopper-v4``, ``PongNoFrameskip-v4``, ``Acrobot-v1``) or short task name
    (``hopper-v5``, ``cartpole-2d``). N-D cart-pole's id needs its ``dims``, so it takes the short name."""
    task = first("task_for_env", env_id)
    if task is not None:
        return task
    try:
        return parse_task(env_id)
    except UnknownNameError:
        known = [i for fam in families() for i in fam.known_env_ids()]
        raise UnknownNameError("environment", env_id, known + get_family("cartpole").known_names()) from None


def task_from_dict(d: dict[str, Any]) -> Task:
    """Rebuild a task from a card's ``task`` mapping and check it is self-consistent. The family is the
    card's ``task.family`` where it has one (cards written before families were data have none: then
    the family that recognises ``env_id`` claims it)."""
    if not isinstance(d, dict):
        raise InvalidDatasetError("card field `task` must be a mapping", field="task")
    named = d.get("family")
    if named is not None:
        if not isinstance(named, str):
            raise InvalidDatasetError(f"card field `task.family` must be a family name, got {named!r}", field="task.family")
        task = get_family(named).task_from_card(d)
    else:
        task = first("task_from_card", d)
    if task is None:
        raise InvalidDatasetError(f"card field `task.env_id`: unsupported environment {d.get('env_id')!r}",
                                  field="task.env_id")
    shape = d.get("observation_shape")
    if shape is not None and tuple(shape) != task.obs_shape:
        raise InvalidDatasetError(
            f"card field `task.observation_shape` is {list(shape)} but {task.label} observes {list(task.obs_shape)}",
            field="task.observation_shape",
        )
    space = d.get("action_space") or {}
    n = space.get("n", (space.get("shape") or [None])[0])
    if n is not None and n != task.n_actions:
        raise InvalidDatasetError(
            f"card field `task.action_space.n` is {n} but {task.label} has {task.n_actions} actions",
            field="task.action_space.n",
        )
    return task


# ---------------------------------------------------------------------------------------- the registry
def register_family(family: TaskFamilyBase | type[TaskFamilyBase], *, replace: bool = False) -> TaskFamilyBase:
    """Add ``family`` (an instance or a class) to the registry; a second family of the same name is refused
    unless ``replace``."""
    fam = family() if isinstance(family, type) else family
    if not isinstance(fam, TaskFamilyBase):
        raise TypeError(f"a task family must subclass distillhub.families.TaskFamily, got {type(fam).__name__}")
    if fam.name in _REGISTRY and not replace and type(_REGISTRY[fam.name]) is not type(fam):
        raise DistillhubError(f"a task family named `{fam.name}` is already registered "
                              f"({type(_REGISTRY[fam.name]).__module__}); pick another name")
    _REGISTRY[fam.name] = fam
    return fam


def _load(target: str) -> Any:
    import importlib

    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _ensure_loaded() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for target in _BUILTIN.values():
        register_family(_load(target))
    from importlib.metadata import entry_points

    builtin = _BUILTIN.keys()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in builtin:
            continue
        try:
            register_family(ep.load())
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break distillhub
            warnings.warn(f"distillhub: task family `{ep.name}` from {ep.value} failed to load: {exc}", stacklevel=2)


def families() -> list[TaskFamilyBase]:
    """Every registered family, built-in ones first, the generic gymnasium family last."""
    _ensure_loaded()
    order = [n for n in _BUILTIN if n != "gym"] + [n for n in _REGISTRY if n not in _BUILTIN] + ["gym"]
    return [_REGISTRY[n] for n in order if n in _REGISTRY]


def get_family(name: str) -> TaskFamilyBase:
    """The family called ``name`` (one line listing the known ones if there is none)."""
    _ensure_loaded()
    if name not in _REGISTRY:
        raise UnknownNameError("task family", name, list(_REGISTRY))
    return _REGISTRY[name]


def first(method: str, *args) -> Task | None:
    """The first family's non-None answer to ``method(*args)``."""
    for fam in families():
        task = getattr(fam, method)(*args)
        if task is not None:
            return task
    return None
