"""The interface of a task family: everything distillhub needs to know about one kind of environment.

A family (N-D cart-pole, Atari, MuJoCo, any gymnasium environment) parses and describes its tasks,
builds their batched evaluation environment and their training environment, names the learner, the
critic and the random agent, imports the authors' files of its kind, checks a dataset's extra
tensors, and draws a dataset. The rest of distillhub asks a task's family (``task.impl``) instead of
testing which family it is. Importing a family module imports neither torch nor an emulator: each
method imports what it uses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from collections.abc import Callable

    import torch

    from distillhub.envs.tasks import Task

__all__ = ["TaskFamily"]


class TaskFamily:
    """One family of tasks. Subclasses set the class attributes and implement the task and environment
    methods; the defaults describe a family of MLP learners on flat observations with no encoder, no
    observation normalisation and float32 play."""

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
        from distillhub.evaluate.guards import _mlp_params

        d, a = task.obs_dim, task.n_actions
        shapes = {(s.L, s.h) for s in specs}
        params = max(_mlp_params(L, h, d, a) for L, h in shapes)
        width = max(h for L, h in shapes if L > 0) if any(L > 0 for L, _ in shapes) else 0
        return params, width, max(L * h for L, h in shapes) + a

    # ------------------------------------------------------------------ learners
    def policy_learner(self, task: Task, level: int = 0):
        """How PPMO and PPO sample, train and run this family's learners (:mod:`distillhub.distill.policies`)."""
        from distillhub.distill.policies import GaussianLearner, MLPLearner

        return GaussianLearner(task) if task.action_space == "continuous" else MLPLearner(task)

    def critic(self, task: Task, g: torch.Generator):
        """The separate value network of PPMO and PPO."""
        from distillhub.distill.common import mlp_critic

        return mlp_critic(task.obs_dim, g)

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
