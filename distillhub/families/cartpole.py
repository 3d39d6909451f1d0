"""N-D cart-pole (the paper's Section 5.1): ``distillhub/NDCartPole-v0`` with ``dims`` degrees of freedom,
observation 4N, 2N actions, batched in torch."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from distillhub.envs import ENV_ID
from distillhub.errors import InvalidDatasetError
from distillhub.families.base import TaskFamily

if TYPE_CHECKING:
    from distillhub.tasks import Task

__all__ = ["ENV_ID", "CartPoleFamily", "cartpole_task"]

_NAME_RE = re.compile(r"^cartpole-(\d+)d$")


def cartpole_task(dims: object) -> Task:
    from distillhub.tasks import Task

    if not isinstance(dims, int) or isinstance(dims, bool) or dims < 1:
        raise InvalidDatasetError(f"cart-pole dims must be a positive integer, got {dims!r}", field="task.env_kwargs.dims")
    return Task(name=f"cartpole-{dims}d", env_id=ENV_ID, env_kwargs={"dims": dims}, obs_shape=(4 * dims,),
                n_actions=2 * dims, max_return=500.0, family="cartpole")


class CartPoleFamily(TaskFamily):
    name = "cartpole"
    summary = "N-D cart-pole (distillhub/NDCartPole-v0): --dims N, alpha_c MLP learners"
    settings_skip = ("family", "game", "env", "encoder_level", "eval_max_steps", "precision", "critic",
                     "reward_clip", "reward_scale")
    batched_ppo = True

    def task_for_name(self, name: str):
        m = _NAME_RE.match(name)
        return cartpole_task(int(m.group(1))) if m and int(m.group(1)) >= 1 else None

    def task_for_env(self, env_id: str) -> Task | None:
        if env_id == ENV_ID:
            raise InvalidDatasetError(f"{ENV_ID} needs its dims: name the task instead, e.g. cartpole-2d", field="env")
        return None

    def task_from_card(self, d: dict[str, Any]):
        if d.get("env_id") != ENV_ID:
            return None
        return cartpole_task((d.get("env_kwargs") or {}).get("dims"))

    def task_from_settings(self, settings):
        return cartpole_task(settings.dims)

    def settings_for_task(self, task):
        return {"dims": int(task.env_kwargs["dims"])}

    def known_names(self) -> list[str]:
        return [f"cartpole-{n}d" for n in range(1, 6)]

    def label(self, task) -> str:
        return task.name  # the id needs dims: the short name says them

    def dataset_name(self, settings, task) -> str:
        return f"cartpole-{settings.dims}d-k{settings.k}"

    def eval_env(self, task, batch_shape, *, device="cpu", max_steps=None, norm=None):
        from distillhub.envs.cartpole import BatchedNDCartPole

        return BatchedNDCartPole(task.env_kwargs["dims"], batch_shape, device=device,
                                 **({"max_steps": max_steps} if max_steps else {}))

    def train_env(self, task, n_envs: int):
        from distillhub.envs.training import CartPoleTrainEnv

        return CartPoleTrainEnv(task.env_kwargs["dims"], n_envs)

    def slot_bytes(self, task, width: int, has_learners: bool) -> float:
        d, a = task.obs_dim, task.n_actions  # float64 state and its temporaries, float32 observation
        return 8 * 8 * d + 4 * (3 * width + 8 * a + 4 * d) + 64

    def initial_states(self, task, env, k, n_envs, g):
        return self.eval_env(task, k).reset(g)  # k fresh episodes' first states

    def infer_legacy_task(self, x, y, hint, where):
        if x.dim() == 2 and y.dim() == 2 and x.shape[1] % 4 == 0 and y.shape[1] == x.shape[1] // 2 and x.shape[1] > 0:
            return cartpole_task(x.shape[1] // 4)
        return None

    def figure(self, ds, max_instances):
        from distillhub.plots.datasets import cartpole_figure

        return cartpole_figure(ds, max_instances or 8)
