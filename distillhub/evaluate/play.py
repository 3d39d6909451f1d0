"""Where and how a dataset's learners play: the task they are scored in (``--env``), the Atari pipeline
(``--pipeline``) and the dtype of play (``--precision``), each refused with one line where it does not fit."""

from __future__ import annotations

import torch

from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError
from distillhub.precision import PRECISIONS
from distillhub.tasks import Task, task_for_env

__all__ = ["play_dtype", "play_task", "scoring_task"]


def scoring_task(dataset: Dataset, env: str | Task | None = None) -> Task:
    """The task to score ``dataset``'s learners in: its own, or ``env`` (a gymnasium id such as
    ``Hopper-v4`` or a short task name) if that is the same environment. Learners trained on a dataset
    only mean something in the environment it was distilled on, so another version of the same MuJoCo
    environment (``-v4`` vs ``-v5``: other dynamics, rewards and sometimes observation sizes) or
    another task is refused with one line saying why."""
    own = dataset.task
    if env is None:
        return own
    other = env if isinstance(env, Task) else task_for_env(env)
    if other.env_id == own.env_id and other.label == own.label:  # N-D cart-pole's label says its dims
        return own  # the dataset's card decides the rest (e.g. the Atari pipeline)
    where = f"dataset `{dataset.name}` was distilled on {own.label}"
    version = own.impl.other_version(own, other)
    if version:
        raise DistillhubError(
            f"{where}; {version}, so the dataset's learners cannot be scored there: "
            f"drop --env or distil a dataset on {other.label}"
        )
    raise DistillhubError(
        f"{where} ({_sizes(own)}); {other.label} is a different task ({_sizes(other)}), so the dataset's learners "
        f"cannot be scored there: drop --env or evaluate a dataset made for {other.label}"
    )


def _sizes(task: Task) -> str:
    obs = f"{task.obs_dim} observed values" if len(task.obs_shape) == 1 else f"observations {list(task.obs_shape)}"
    return f"{obs}, {task.n_actions} actions"


def play_task(dataset: Dataset, pipeline: str | None = None) -> Task:
    """The task ``dataset``'s learners play: its own, or for an Atari dataset the same game through
    ``pipeline`` (``ale-vector`` or ``gymnasium``; ``None`` or ``dataset``: the card's). The two
    pipelines give the same frames except right after a reset (gymnasium zero-pads the frame stack,
    ale-vector repeats the first frame), and ale-vector steps its emulators in C++ threads, so it plays
    a gymnasium-made dataset faster."""
    own = dataset.task
    if pipeline in (None, "dataset"):
        return own
    from distillhub.families import families

    known = sorted({p for fam in families() for p in fam.pipelines})
    if pipeline not in known:
        raise DistillhubError(f"--pipeline must be dataset, {' or '.join(known)}; got `{pipeline}`")
    if pipeline not in own.impl.pipelines:
        raise DistillhubError(f"--pipeline {pipeline} is for Atari datasets; `{dataset.name}` is a {own.family} "
                              "dataset: drop --pipeline")
    if own.env_kwargs.get("pipeline", own.impl.pipelines[0]) == pipeline:
        return own
    return own.impl.with_pipeline(own, pipeline)


def play_dtype(precision: str, dataset: Dataset) -> torch.dtype:
    """The dtype ``dataset``'s learners play in for ``--precision``: float32, or bfloat16 on Atari."""
    if precision not in PRECISIONS:
        raise DistillhubError(f"--precision must be one of {', '.join(PRECISIONS)}, got `{precision}`")
    if precision not in dataset.task.impl.precisions:
        raise DistillhubError(
            f"--precision {precision} is for Atari datasets (the Nature CNN, whose inference it speeds up); "
            f"`{dataset.name}` is a {dataset.task.family} dataset, whose small MLP learners play in float32: "
            "drop --precision"
        )
    return PRECISIONS[precision]
