"""PPMO: Proximal Policy Meta-Optimisation of a distilled dataset (the paper's Algorithm 1).

Each meta-epoch samples a learner init from Lambda, trains it one SGD step on the dataset, rolls
the resulting policy out in the real environment, then for ``policy_epochs`` passes over shuffled
minibatches re-trains the *same* init on the *current* dataset (differentiably, through
``torch.func.grad``) and backpropagates PPO's clipped loss into ``x``, ``y`` and ``inner_lr``,
while the critic learns its value loss the ordinary way.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import torch

from distillhub.dataset import Dataset
from distillhub.distill.common import EpisodeTracker, collect_rollout, make_critic, ppo_policy_loss
from distillhub.distill.runlog import (
    code_version, drive, hardware, plot_curves, save_checkpoint, start, write_curves,
)
from distillhub.distill.settings import PPMOSettings
from distillhub.envs.tasks import cartpole_task
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import evaluate
from distillhub.learners.distributions import get_distribution
from distillhub.learners.stack import MLPStack, mlp_forward, sgd_step

__all__ = ["PPMORun", "distill_cartpole", "SELECTION_SEED", "FINAL_SEED"]

SELECTION_SEED = 1234  # periodic evaluations (model selection)
FINAL_SEED = 0  # the card's reported evaluation, on fresh learners and episodes


class PPMORun:
    """One resumable PPMO run writing into ``out_dir`` (checkpoint, curves, final dataset)."""

    def __init__(self, settings: PPMOSettings, out_dir: str | Path, *, name: str | None = None) -> None:
        self.s = settings
        self.task = cartpole_task(settings.dims)
        if self.s.k <= 0:
            self.s = dataclasses.replace(self.s, k=self.task.k_min)
        self.name = name or f"cartpole-{self.s.dims}d-k{self.s.k}"
        self.out = Path(out_dir)
        self.dist = get_distribution(self.s.distribution)
        probe = {str(sp) for sp in self.dist.sample(8, torch.Generator().manual_seed(0))}
        self._learner_spec = probe.pop() if len(probe) == 1 else self.dist.description
        self._init_state()

    # ------------------------------------------------------------------ state
    def _init_state(self) -> None:
        s, task = self.s, self.task
        self.g = torch.Generator().manual_seed(s.seed)
        self.env = task.batched_env(s.n_envs)
        if s.x_init == "states":
            probe = task.batched_env(s.k)
            x0 = probe.reset(self.g)
        elif s.x_init == "normal":
            x0 = torch.randn(s.k, task.obs_dim, generator=self.g)
        else:
            raise DistillhubError(f"--x-init must be 'normal' or 'states', got {s.x_init!r}")
        self.x = torch.nn.Parameter(x0)
        self.y = torch.nn.Parameter(torch.randn(s.k, task.n_actions, generator=self.g))
        self.lr = torch.nn.Parameter(torch.tensor(float(s.inner_lr)))
        self.critic = make_critic(task.obs_dim, self.g)
        self.opt_data = torch.optim.Adam([self.x, self.y, self.lr], lr=s.lr, eps=s.adam_eps)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=s.lr, eps=s.adam_eps)
        self.obs = self.env.reset(self.g)
        self.tracker = EpisodeTracker(s.n_envs)
        self.epoch = 0
        self.elapsed = 0.0
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None

    def state_dict(self) -> dict[str, Any]:
        return {
            "settings": dataclasses.asdict(self.s), "name": self.name,
            "x": self.x.detach().clone(), "y": self.y.detach().clone(), "lr": self.lr.detach().clone(),
            "critic": self.critic.state_dict(), "opt_data": self.opt_data.state_dict(),
            "opt_critic": self.opt_critic.state_dict(), "rng": self.g.get_state(),
            "env_state": self.env.state.clone(), "env_steps": self.env.steps.clone(), "obs": self.obs.clone(),
            "tracker": self.tracker.state(), "epoch": self.epoch, "elapsed": self.elapsed,
            "history": self.history, "best": self.best,
        }

    def load_state_dict(self, st: dict[str, Any]) -> None:
        mine = dataclasses.asdict(self.s)
        budget_keys = {"meta_epochs", "time_budget_s", "checkpoint_every_s", "checkpoint_every", "threads"}
        diff = [k for k in mine if k not in budget_keys and st["settings"].get(k) != mine[k]]
        if diff:
            raise DistillhubError(
                f"--resume: the checkpoint was made with different settings ({', '.join(diff)}); "
                "resume with the same settings or start a new --out folder"
            )
        with torch.no_grad():
            self.x.copy_(st["x"]); self.y.copy_(st["y"]); self.lr.copy_(st["lr"])
        self.critic.load_state_dict(st["critic"])
        self.opt_data.load_state_dict(st["opt_data"])
        self.opt_critic.load_state_dict(st["opt_critic"])
        self.g.set_state(st["rng"])
        self.env.state, self.env.steps = st["env_state"].clone(), st["env_steps"].clone()
        self.env.done.zero_()
        self.obs = st["obs"].clone()
        self.tracker.load(st["tracker"])
        self.epoch, self.elapsed = st["epoch"], st["elapsed"]
        self.history, self.best = list(st["history"]), st["best"]

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def checkpoint(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(self.checkpoint_path, self.state_dict())
        write_curves(self.out / "curves.csv", self.history)

    # ------------------------------------------------------------------ one meta-epoch
    def meta_epoch(self) -> dict[str, Any]:
        s, task = self.s, self.task
        spec = self.dist.sample(1, self.g)[0]
        theta0 = MLPStack.init([spec], task.obs_dim, task.n_actions, self.g).params
        act = spec.act
        with torch.no_grad():
            theta1 = sgd_step(theta0, self.x, self.y, self.lr, act)

        def policy(obs: torch.Tensor) -> torch.Tensor:
            return mlp_forward(theta1, obs.unsqueeze(0), act).squeeze(0)

        roll, self.obs = collect_rollout(
            policy, self.critic, self.env, self.obs, s.n_steps, self.g, self.tracker,
            gamma=s.gamma, gae_lambda=s.gae_lambda,
        )
        flat = roll.flat()
        n = flat.actions.shape[0]
        stats: dict[str, float] = {"pg_loss": 0.0, "v_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clipfrac": 0.0}
        updates = 0
        for _ in range(s.policy_epochs):
            perm = torch.randperm(n, generator=self.g)
            for lo in range(0, n, s.minibatch):
                mb = perm[lo : lo + s.minibatch]
                theta = sgd_step(theta0, self.x, self.y, self.lr, act)
                logits = mlp_forward(theta, flat.obs[mb].unsqueeze(0), act).squeeze(0)
                loss, st = ppo_policy_loss(
                    logits, flat.actions[mb], flat.logprobs[mb], flat.advantages[mb], clip=s.clip, ent_coef=s.ent_coef
                )
                self.opt_data.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_([self.x, self.y, self.lr], s.max_grad_norm)
                self.opt_data.step()
                with torch.no_grad():
                    self.lr.clamp_(min=s.inner_lr_min)
                v = self.critic(flat.obs[mb]).squeeze(-1)
                v_loss = 0.5 * (v - flat.returns[mb]).pow(2).mean()
                self.opt_critic.zero_grad(set_to_none=True)
                (s.vf_coef * v_loss).backward()
                torch.nn.utils.clip_grad_norm_(self.critic.parameters(), s.max_grad_norm)
                self.opt_critic.step()
                for key in ("pg_loss", "entropy", "approx_kl", "clipfrac"):
                    stats[key] += float(st[key])
                stats["v_loss"] += float(v_loss.detach())
                updates += 1
        row = {k: v / updates for k, v in stats.items()}
        row["inner_lr"] = float(self.lr.detach())
        row["train_return"] = self.tracker.mean
        return row

    # ------------------------------------------------------------------ driver
    def current_dataset(self, x=None, y=None, lr=None) -> Dataset:
        return Dataset.from_tensors(
            self.x if x is None else x, self.y if y is None else y, self.lr if lr is None else lr, self.task,
            name=self.name, distribution=self.s.distribution, learner_spec=self._learner_spec,
            provenance={"kind": "distilled", "algorithm": "ppmo"},
        )

    def periodic_eval(self) -> float:
        res = evaluate(self.current_dataset(), self.s.distribution, n_learners=self.s.eval_learners,
                       n_episodes=self.s.eval_episodes, seed=SELECTION_SEED)
        score = float(res.scores.mean())
        if self.best is None or score >= self.best["score"]:
            self.best = {"score": score, "epoch": self.epoch, "x": self.x.detach().clone(),
                         "y": self.y.detach().clone(), "lr": self.lr.detach().clone(), "elapsed": self.elapsed}
        return score

    def run(self, *, resume: bool = False, progress: bool = True) -> Dataset:
        start(self, resume=resume)
        drive(self, total=self.s.meta_epochs, desc=f"PPMO {self.name}", counter="meta_epoch", step=self.meta_epoch,
              evaluate=self.periodic_eval, progress=progress,
              postfix=lambda row: {"ret": f"{row['train_return']:.0f}", "lr": f"{row['inner_lr']:.3g}",
                                   "best": f"{self.best['score']:.0f}" if self.best else "-"})
        return self.finish()

    def finish(self) -> Dataset:
        """Evaluate the last dataset too, pick the best, score it (100 x 100) and save the artifact."""
        if self.epoch and (not self.history or "eval_score" not in self.history[-1]):
            self.periodic_eval()
        best = self.best or {"x": self.x.detach(), "y": self.y.detach(), "lr": self.lr.detach(), "epoch": self.epoch,
                             "score": math.nan, "elapsed": self.elapsed}
        ds = self.current_dataset(best["x"], best["y"], best["lr"])
        ds.card.meta["provenance"] = {
            "kind": "distilled", "algorithm": "ppmo", "meta_epochs": self.epoch, "selected_meta_epoch": best["epoch"],
            "selection": f"best periodic {self.s.eval_learners}x{self.s.eval_episodes} evaluation (seed {SELECTION_SEED})",
            "seed": self.s.seed, "wall_time_s": round(self.elapsed, 1), "selected_at_s": round(best["elapsed"], 1),
            "hardware": hardware(), "code_version": code_version(), "settings": dataclasses.asdict(self.s),
        }
        ds.card.meta["description"] = (
            f"Distilled by distillhub's PPMO on {self.task.name} for the `{self.s.distribution}` learner distribution."
        )
        res = evaluate(ds, self.s.distribution, n_learners=100, n_episodes=100, seed=FINAL_SEED)
        ds.add_result(res.row())
        ds.save(self.out / "dataset")
        write_curves(self.out / "curves.csv", self.history)
        plot_curves(self.out / "curves.png", self.history, x="meta_epoch", title=f"PPMO {self.name}")
        return ds


def distill_cartpole(settings: PPMOSettings, out_dir: str | Path, *, resume: bool = False, progress: bool = True) -> Dataset:
    """Run (or resume) PPMO on N-D cart-pole and return the saved dataset."""
    return PPMORun(settings, out_dir).run(resume=resume, progress=progress)
