"""PPO trained directly on the environment: the RL baseline distillation is compared with."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from distillhub.distill.common import EpisodeTracker, collect_rollout, make_critic, ppo_policy_loss
from distillhub.distill.runlog import drive, plot_curves, save_checkpoint, start, write_curves
from distillhub.distill.settings import PPOSettings
from distillhub.envs.tasks import cartpole_task
from distillhub.evaluate.core import cell_seeds, score_policies
from distillhub.evaluate.stats import summarize
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward

__all__ = ["PPORun"]


class PPORun:
    """A resumable PPO run on N-D cart-pole; the policy is a learner-spec MLP trained with Adam."""

    def __init__(self, settings: PPOSettings, out_dir: str | Path) -> None:
        self.s = settings
        self.task = cartpole_task(settings.dims)
        self.out = Path(out_dir)
        self.spec = LearnerSpec.parse(settings.learner)
        s, task = self.s, self.task
        self.g = torch.Generator().manual_seed(s.seed)
        self.params = [torch.nn.Parameter(p) for p in MLPStack.init([self.spec], task.obs_dim, task.n_actions, self.g).params]
        self.critic = make_critic(task.obs_dim, self.g)
        self.opt = torch.optim.Adam([*self.params, *self.critic.parameters()], lr=s.lr, eps=s.adam_eps)
        self.env = task.batched_env(s.n_envs)
        self.obs = self.env.reset(self.g)
        self.tracker = EpisodeTracker(s.n_envs)
        self.epoch, self.elapsed = 0, 0.0
        self.history: list[dict[str, Any]] = []

    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        return mlp_forward(tuple(self.params), obs.unsqueeze(-3) if obs.dim() == 2 else obs, self.spec.act).squeeze(0)

    def state_dict(self) -> dict[str, Any]:
        return {"settings": dataclasses.asdict(self.s), "params": [p.detach().clone() for p in self.params],
                "critic": self.critic.state_dict(), "opt": self.opt.state_dict(), "rng": self.g.get_state(),
                "env_state": self.env.state.clone(), "env_steps": self.env.steps.clone(), "obs": self.obs.clone(),
                "tracker": self.tracker.state(), "epoch": self.epoch, "elapsed": self.elapsed, "history": self.history}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        with torch.no_grad():
            for p, q in zip(self.params, st["params"]):
                p.copy_(q)
        self.critic.load_state_dict(st["critic"])
        self.opt.load_state_dict(st["opt"])
        self.g.set_state(st["rng"])
        self.env.state, self.env.steps = st["env_state"].clone(), st["env_steps"].clone()
        self.env.done.zero_()
        self.obs = st["obs"].clone()
        self.tracker.load(st["tracker"])
        self.epoch, self.elapsed, self.history = st["epoch"], st["elapsed"], list(st["history"])

    def epoch_step(self) -> dict[str, Any]:
        s = self.s
        roll, self.obs = collect_rollout(self.policy, self.critic, self.env, self.obs, s.n_steps, self.g, self.tracker,
                                         gamma=s.gamma, gae_lambda=s.gae_lambda)
        flat = roll.flat()
        n = flat.actions.shape[0]
        acc = {"pg_loss": 0.0, "v_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0}
        updates = 0
        for _ in range(s.policy_epochs):
            perm = torch.randperm(n, generator=self.g)
            for lo in range(0, n, s.minibatch):
                mb = perm[lo : lo + s.minibatch]
                loss, st = ppo_policy_loss(self.policy(flat.obs[mb]), flat.actions[mb], flat.logprobs[mb],
                                           flat.advantages[mb], clip=s.clip, ent_coef=s.ent_coef)
                v_loss = 0.5 * (self.critic(flat.obs[mb]).squeeze(-1) - flat.returns[mb]).pow(2).mean()
                self.opt.zero_grad(set_to_none=True)
                (loss + s.vf_coef * v_loss).backward()
                torch.nn.utils.clip_grad_norm_([*self.params, *self.critic.parameters()], s.max_grad_norm)
                self.opt.step()
                for key in ("pg_loss", "entropy", "approx_kl"):
                    acc[key] += float(st[key])
                acc["v_loss"] += float(v_loss.detach())
                updates += 1
        row = {k: v / updates for k, v in acc.items()}
        row["train_return"] = self.tracker.mean
        return row

    def evaluate(self, n_copies: int, n_episodes: int, seed: int) -> dict[str, Any]:
        g = torch.Generator().manual_seed(cell_seeds(seed)[1])
        with torch.no_grad():
            params = tuple(p.detach().expand(n_copies, *p.shape[1:]) for p in self.params)
            scores = score_policies(lambda o: mlp_forward(params, o, self.spec.act), self.task, n_copies, n_episodes,
                                    generator=g)
        return {"n_learners": n_copies, "n_episodes": n_episodes, **summarize(scores.double().numpy(), seed=seed)}

    def checkpoint(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(self.checkpoint_path, self.state_dict())
        write_curves(self.out / "curves.csv", self.history)

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def run(self, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
        start(self, resume=resume)
        drive(self, total=self.s.epochs, desc=f"PPO cartpole-{self.s.dims}d", counter="epoch", step=self.epoch_step,
              evaluate=lambda: self.evaluate(self.s.eval_learners, self.s.eval_episodes, 1234)["mean"],
              postfix=lambda row: {"ret": f"{row['train_return']:.0f}"}, progress=progress)
        plot_curves(self.out / "curves.png", self.history, x="epoch", title=f"PPO cartpole-{self.s.dims}d")
        return self.evaluate(10, 100, 0)
