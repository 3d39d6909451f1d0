"""The base class of distillhub's task families: :class:`distillhub.tasks.TaskFamilyBase`'s interface with
the MLP policy and critic that PPMO and PPO use on flat observations (:mod:`distillhub.policies`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from distillhub.tasks import TaskFamilyBase

if TYPE_CHECKING:
    import torch

    from distillhub.tasks import Task

__all__ = ["TaskFamily"]


class TaskFamily(TaskFamilyBase):
    """One family of tasks. Subclasses set the class attributes and implement the task and environment
    methods; the defaults describe a family of MLP learners on flat observations with no encoder, no
    observation normalisation and float32 play."""

    def policy_learner(self, task: Task, level: int = 0):
        """How PPMO and PPO sample, train and run this family's learners (:mod:`distillhub.policies`)."""
        from distillhub.policies import GaussianLearner, MLPLearner

        return GaussianLearner(task) if task.action_space == "continuous" else MLPLearner(task)

    def critic(self, task: Task, g: torch.Generator):
        """The separate value network of PPMO and PPO."""
        from distillhub.policies import mlp_critic

        return mlp_critic(task.obs_dim, g)
