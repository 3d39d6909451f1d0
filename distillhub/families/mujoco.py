"""MuJoCo (the paper's Section 5.3): gymnasium's ``<Env>-v4`` (the published datasets) or ``-v5``,
Gaussian MLP learners, observations normalised by a running mean/variance frozen into the dataset."""

from __future__ import annotations

from typing import Any, ClassVar

from distillhub.errors import DistillhubError, InvalidDatasetError, UnknownNameError
from distillhub.families.base import TaskFamily

__all__ = ["MUJOCO_SIZES", "MUJOCO_V4", "MUJOCO_V5", "MuJoCoFamily", "mujoco_task"]

# gymnasium -v4 observation and action sizes of the published MuJoCo datasets
MUJOCO_V4 = {
    "Ant": (27, 8), "HalfCheetah": (17, 6), "Hopper": (11, 3), "Humanoid": (376, 17), "HumanoidStandup": (376, 17),
    "InvertedDoublePendulum": (11, 1), "Reacher": (11, 2), "Walker2d": (17, 6),
}
# gymnasium 1.4 -v5 sizes with default kwargs (Ant-v5 includes contact forces, Humanoid-v5 drops the
# world-body entries, InvertedDoublePendulum-v5 and Reacher-v5 drop unused entries)
MUJOCO_V5 = {
    "Ant": (105, 8), "HalfCheetah": (17, 6), "Hopper": (11, 3), "Humanoid": (348, 17), "HumanoidStandup": (348, 17),
    "InvertedDoublePendulum": (9, 1), "Reacher": (10, 2), "Walker2d": (17, 6),
}
MUJOCO_SIZES = {"v4": MUJOCO_V4, "v5": MUJOCO_V5}
MUJOCO_SLOT_BYTES, MUJOCO_BYTES_PER_OBS = 500_000, 1_600
"""Measured resident memory of one evaluation episode slot (gymnasium's SyncVectorEnv: Hopper-v4 0.55 MB,
Humanoid-v4 1.1 MB), as a base plus a part per observation dimension."""
PREPROCESSING = "observations normalised by running mean/variance, clipped to +-10"


def mujoco_task(env: str, version: str = "v4"):
    """``env`` (``Hopper``) at gymnasium ``version`` ``v4`` (the published datasets; short name ``hopper``)
    or ``v5`` (short name ``hopper-v5``): the version decides the observation and action sizes."""
    from distillhub.tasks import Task

    if env not in MUJOCO_V4:
        raise UnknownNameError("MuJoCo environment", env, MUJOCO_V4)
    if version not in MUJOCO_SIZES:
        raise InvalidDatasetError(
            f"{env}-{version} is not supported: distillhub knows {env}-v4 and {env}-v5", field="task.env_id"
        )
    obs, act = MUJOCO_SIZES[version][env]
    return Task(
        name=env.lower() if version == "v4" else f"{env.lower()}-{version}", env_id=f"{env}-{version}",
        obs_shape=(obs,), action_space="continuous", n_actions=act, preprocessing=PREPROCESSING, family="mujoco",
    )


class MuJoCoFamily(TaskFamily):
    name = "mujoco"
    summary = "gymnasium MuJoCo (--env Hopper-v4 ...): Gaussian MLP learners, observation statistics in the dataset"
    settings_defaults: ClassVar[dict[str, Any]] = {
        "clip": 0.1, "ent_coef": 0.0, "eval_every": 25, "eval_learners": 20, "eval_episodes": 5, "final_learners": 20,
        "final_episodes": 5, "k": 64, "inner_lr_lr": 5e-6,
    }
    settings_skip = ("family", "dims", "game", "encoder_level", "precision", "critic")
    normalises_observations = True

    # ------------------------------------------------------------------ tasks
    def task_for_name(self, name: str):
        for env in MUJOCO_V4:
            if name == env.lower():
                return mujoco_task(env)
            if name == f"{env.lower()}-v5":
                return mujoco_task(env, "v5")
        return None

    def task_for_env(self, env_id: str):
        env, _, version = env_id.rpartition("-")
        return mujoco_task(env, version) if env in MUJOCO_V4 else None  # an unknown version: a line naming the known

    def task_from_settings(self, settings):
        env, _, version = settings.env.rpartition("-")
        if version not in MUJOCO_SIZES or not env:
            raise DistillhubError(f"--env must be a gymnasium MuJoCo id such as Hopper-v4 or Reacher-v5, got `{settings.env}`")
        return mujoco_task(env, version)

    def known_names(self) -> list[str]:
        return [e.lower() for e in MUJOCO_V4] + [f"{e.lower()}-v5" for e in MUJOCO_V4]

    def known_env_ids(self) -> list[str]:
        return [f"{e}-{v}" for e in MUJOCO_V4 for v in MUJOCO_SIZES]

    def other_version(self, own, other) -> str | None:
        if other.family != self.name or own.env_id.rpartition("-")[0] != other.env_id.rpartition("-")[0]:
            return None
        sizes = (f"both observe {own.obs_dim} values" if other.obs_dim == own.obs_dim
                 else f"{other.label} observes {other.obs_dim} values where {own.label} observes {own.obs_dim}")
        return (f"{other.label} is another version of that environment (gymnasium changed rewards, dynamics "
                f"or observations between -v4 and -v5; {sizes})")

    # ------------------------------------------------------------------ environments
    def eval_env(self, task, batch_shape, *, device="cpu", max_steps=None, norm=None):
        from distillhub.envs.mujoco import BatchedMuJoCo, RunningNorm

        return BatchedMuJoCo(task.env_id, batch_shape, device=device, max_steps=max_steps,
                             norm=norm if norm is not None else RunningNorm(task.obs_dim, frozen=True))

    def train_env(self, task, n_envs: int):
        from distillhub.envs.training import MuJoCoTrainEnv

        return MuJoCoTrainEnv(task.env_id, n_envs)

    def random_sample(self, task, device):
        from distillhub.envs.vector import uniform_box_sampler

        return uniform_box_sampler(task.env_id, device)

    def slot_bytes(self, task, width: int, has_learners: bool) -> float:
        return MUJOCO_SLOT_BYTES + MUJOCO_BYTES_PER_OBS * task.obs_dim + 4 * (3 * width + 8 * task.n_actions)

    # ------------------------------------------------------------------ datasets
    def size_hint(self, task, n: int) -> str:
        if n == task.obs_dim:
            return ""
        env, _, version = task.env_id.rpartition("-")
        for other, sizes in MUJOCO_SIZES.items():
            if other != version and sizes[env][0] == n:
                return f" ({n} is what {env}-{other} observes: a dataset distilled there says task.env_id {env}-{other})"
        return ""

    def infer_legacy_task(self, x, y, hint, where):
        envs = [e for e, (o, a) in MUJOCO_V4.items() if x.dim() == 2 and y.dim() == 2 and (o, a) == (x.shape[1], y.shape[1])]
        if hint in envs:
            return mujoco_task(hint)
        if len(envs) == 1:
            return mujoco_task(envs[0])
        raise InvalidDatasetError(
            f"{where}: x {list(x.shape)} and y_mean {list(y.shape)} fit "
            f"{', '.join(envs) or 'no known MuJoCo -v4 environment'}; pass the task explicitly (--task walker2d)", field="x")

    def legacy_card(self) -> dict[str, Any]:
        return {"distribution": "lambda-gaussian", "learner_spec": None,
                "provenance": {"obs_normalization": "not saved upstream: estimate it by a warm-up before scoring"}}

    def figure(self, ds, max_instances):
        from distillhub.plots.datasets import mujoco_figure

        return mujoco_figure(ds, max_instances or 128)
