"""The ground truth of a fidelity study: PPO training of each architecture, dispatched by task.

Cart-pole architectures train many at once in one batched environment (:mod:`distillhub.fidelity.batched_ppo`);
any other task's train one by one, each exactly as ``distillhub rl`` trains it (:func:`train_one`). This module
holds the PPO settings of a study (:class:`PPOConfig`), what a trained policy reports (:class:`PolicyResult`),
and which path a task takes.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, fields, make_dataclass
from typing import TYPE_CHECKING

import torch

from distillhub.distill.settings import PPOSettings
from distillhub.errors import UnsupportedTaskError
from distillhub.learners.spec import LearnerSpec
from distillhub.tasks import Task

__all__ = [
    "PPO_FIELDS",
    "PPOConfig",
    "PolicyResult",
    "UnsupportedTaskError",
    "check_trainable",
    "effective_config",
    "one_by_one",
    "ppo_settings",
    "shape_key",
    "train_one",
]

Params = tuple[torch.Tensor, ...]


PPO_FIELDS = ("n_envs", "n_steps", "policy_epochs", "minibatch", "gamma", "gae_lambda", "clip", "ent_coef", "vf_coef",
              "max_grad_norm", "lr", "adam_eps")
"""The fields of :class:`PPOConfig`: these settings of :class:`~distillhub.distill.settings.PPOSettings`."""


if TYPE_CHECKING:
    @dataclass(frozen=True)
    class _PPOFields:
        """The fields ``make_dataclass`` gives :class:`PPOConfig` below, spelled out for the type checker, which
        cannot follow ``make_dataclass`` (their defaults are ``PPOSettings``', as there)."""

        n_envs: int = PPOSettings.n_envs
        n_steps: int = PPOSettings.n_steps
        policy_epochs: int = PPOSettings.policy_epochs
        minibatch: int = PPOSettings.minibatch
        gamma: float = PPOSettings.gamma
        gae_lambda: float = PPOSettings.gae_lambda
        clip: float = PPOSettings.clip
        ent_coef: float = PPOSettings.ent_coef
        vf_coef: float = PPOSettings.vf_coef
        max_grad_norm: float = PPOSettings.max_grad_norm
        lr: float = PPOSettings.lr
        adam_eps: float = PPOSettings.adam_eps
else:
    _PPOFields = object


class _PPOConfigMethods(_PPOFields):
    def __post_init__(self) -> None:
        # the rules of `distillhub rl`'s same settings: one validator for the CLI, the API and a YAML `ppo:` mapping
        from distillhub.distill.settings import COMMON_RULES, check_fields

        check_fields(self, {name: COMMON_RULES[name] for name in PPO_FIELDS})

    @property
    def rollout_steps(self) -> int:
        return self.n_envs * self.n_steps

    def epochs_for(self, env_steps: int) -> int:
        """Rollouts for a budget of ``env_steps`` environment steps per policy (rounded up)."""
        return max(1, -(-int(env_steps) // self.rollout_steps))

    def to_dict(self) -> dict:
        return asdict(self)


if TYPE_CHECKING:
    class PPOConfig(_PPOConfigMethods):
        """PPO's algorithm settings for ground truth (frozen): built by ``make_dataclass`` below."""
else:
    PPOConfig = make_dataclass(
        "PPOConfig", [(f.name, f.type, field(default=f.default)) for f in fields(PPOSettings) if f.name in PPO_FIELDS],
        bases=(_PPOConfigMethods,), frozen=True,
        namespace={"__module__": __name__, "__doc__": """PPO's algorithm settings for ground truth (frozen): the fields
    :data:`PPO_FIELDS` of :class:`~distillhub.distill.settings.PPOSettings`, with their types, meanings and defaults
    (``distillhub rl cartpole``'s), so a cached result means what that command means; here every policy clips its
    own gradient norm."""})


@dataclass
class PolicyResult:
    """One trained policy: its final score under the evaluator's protocol and its training curve."""

    spec: LearnerSpec
    seed: int
    score: float
    """Mean return over ``episodes`` episodes with sampled actions."""
    returns: list[float]
    """Each scoring episode's return."""
    train_returns: list[float]
    """Mean return of the training episodes that ended in each rollout (NaN where none ended)."""
    env_steps: int
    seconds: float
    params: Params | None = None


def one_by_one(task: Task) -> bool:
    """Whether ``task``'s ground truth is ``distillhub rl``'s PPO run once per policy (:func:`train_one`): every
    family with a training environment but no batched trainer (MuJoCo, gym, Atari, a registered family). N-D
    cart-pole trains hundreds at once (:class:`BatchedPPO`). On Atari one policy costs minutes of CPU per 10k
    environment steps (its CNN), so a CPU study there is small: few architectures, a short budget."""
    from distillhub.families.base import TaskFamily

    return not task.impl.batched_ppo and type(task.impl).train_env is not TaskFamily.train_env


def check_trainable(task: Task) -> None:
    """Refuse, in one line, a task this module has no PPO ground truth for: a family without a training
    environment (``train_env``), which ``distillhub rl`` cannot train either."""
    if not (task.impl.batched_ppo or one_by_one(task)):
        raise UnsupportedTaskError(
            f"{task.label} is a{'n' if task.family[0] in 'aeiou' else ''} {task.family} task, and its family has no "
            "RL trainer (no train_env), so this study cannot rank its architectures by RL: give its family a "
            "train_env (see distillhub/families/base.py) or study a cart-pole, MuJoCo, gym or Atari dataset"
        )


def effective_config(task: Task, config: PPOConfig) -> PPOConfig:
    """The PPO settings a ground-truth policy of ``task`` trains with. N-D cart-pole: ``config`` as it is.
    MuJoCo and gym: a setting left at :class:`PPOConfig`'s default (``distillhub rl cartpole``'s) takes the
    family's own ``distillhub rl`` default instead (MuJoCo's clip 0.1 and no entropy bonus), so a MuJoCo study
    trains what ``distillhub rl mujoco`` trains unless a setting is given."""
    if task.impl.batched_ppo:
        return config
    from distillhub.distill.settings import family_defaults

    base, family = PPOConfig(), family_defaults(PPOSettings, task.family)
    return PPOConfig(**{f: family.get(f, getattr(config, f)) if getattr(config, f) == getattr(base, f) else getattr(config, f)
                        for f in PPO_FIELDS})


def ppo_settings(task: Task, spec: LearnerSpec, seed: int, *, env_steps: int, config: PPOConfig,
                 device: str = "cpu") -> PPOSettings:
    """``distillhub rl``'s settings for one ground-truth policy: the family's defaults, ``config`` (see
    :func:`effective_config`), ``spec`` and ``seed``, and as many epochs as ``env_steps`` needs (whole rollouts)."""
    from distillhub.distill.ppmo import task_of
    from distillhub.distill.settings import family_defaults

    cfg = effective_config(task, config)
    s = PPOSettings(**{**family_defaults(PPOSettings, task.family), "family": task.family,
                       **task.impl.settings_for_task(task), **cfg.to_dict(), "learner": str(spec), "seed": int(seed),
                       "epochs": cfg.epochs_for(env_steps), "eval_every": 0, "threads": 1, "device": str(device)})
    trains = task_of(s)
    if (trains.name, trains.env_id) != (task.name, task.env_id):  # (Atari trains through its own pipeline)
        raise UnsupportedTaskError(f"{task.label}: its family's settings_for_task names {trains.label} instead; "
                                   "its ground truth would train on another environment")
    return s


def train_one(task: Task, spec: LearnerSpec, seed: int, *, env_steps: int, config: PPOConfig, episodes: int,
              device: str = "cpu", on_epoch=None) -> PolicyResult:
    """One policy trained by ``distillhub rl``'s PPO (:class:`~distillhub.distill.ppo.PPORun`, its settings from
    :func:`ppo_settings`) and scored over ``episodes`` episodes with sampled actions: exactly the policy
    ``distillhub rl FAMILY --learner SPEC --seed SEED --epochs N`` trains, without its run folder."""
    import tempfile

    from distillhub.distill.ppo import PPORun

    settings = ppo_settings(task, spec, seed, env_steps=env_steps, config=config, device=device)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="distillhub-gt-") as tmp:
        run = PPORun(settings, tmp)
        try:
            train_returns = []
            for epoch in range(settings.epochs):
                train_returns.append(float(run.epoch_step()["train_return"]))
                run.epoch += 1
                if on_epoch is not None:
                    on_epoch(epoch + 1, settings.epochs)
            # `episodes` copies of the policy, one episode each: every episode's return
            returns = run.scores(episodes, 1, int(seed)).double().cpu().flatten().tolist()
        finally:
            run.env.close()
    return PolicyResult(spec, int(seed), float(sum(returns) / len(returns)), returns, train_returns,
                        settings.epochs * settings.n_envs * settings.n_steps, time.perf_counter() - start)


def shape_key(spec: LearnerSpec) -> tuple[int, int, str]:
    """Policies with this key are one stack (initialisation and gains do not change a shape)."""
    return (spec.L, spec.h if spec.L else 0, spec.act if spec.L else "linear")
