"""PPO trained directly on the environment: the RL baseline distillation is compared with.

The policy is the same network a learner is (alpha_c on cart-pole, the Gaussian MLP on MuJoCo,
alpha_a on Atari), trained with Adam together with a separate critic; environments, rollouts and
checkpoints are PPMO's (see :mod:`distillhub.envs.training`). On ``settings.device`` live the policy,
the critic and the updates; the environments and the generator stay on the CPU, as in PPMO.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from distillhub.distill.common import (
    EpisodeTracker,
    check_reward_settings,
    clipped_surrogate,
    collect_rollout,
    ppo_epochs,
)
from distillhub.distill.ppmo import FINAL_SEED, SELECTION_SEED, check_resume_settings, resumed_precision, task_of
from distillhub.distill.runlog import drive, plot_curves, save_checkpoint, start, write_curves, write_run_summary
from distillhub.distill.settings import PPOSettings, check_run, field_defaults
from distillhub.envs.training import make_train_env
from distillhub.evaluate.core import cell_seeds, score_policies
from distillhub.evaluate.stats import summarize
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import check_device
from distillhub.policies import make_critic, policy_for
from distillhub.precision import autocast, frames_for, resolve_precision

__all__ = ["PPORun"]


class PPORun:
    """A resumable PPO run; the policy is a learner-spec network trained with Adam."""

    def __init__(self, settings: PPOSettings, out_dir: str | Path) -> None:
        self.device = check_device(settings.device)  # cuda where there is none: one line, before anything runs
        self.auto_precision = settings.precision == "auto"  # chosen for this device here; a resume keeps the saved one
        self.s = dataclasses.replace(settings, precision=resolve_precision(settings.precision, self.device))
        check_reward_settings(self.s.reward_clip, self.s.reward_scale)
        self.task = task_of(settings)
        check_run(self.s, self.task)  # its memory estimate, before anything is allocated
        self.out = Path(out_dir)
        self.spec = LearnerSpec.parse(settings.learner)
        autocast(self.s.precision, self.device)  # an unknown precision fails here, before any environment starts
        s, task, dev = self.s, self.task, self.device
        self.family = policy_for(task, 0)
        self.g = torch.Generator().manual_seed(s.seed)  # drawn on the CPU on every device, then moved
        self.params = [torch.nn.Parameter(p.clone().to(dev)) for p in self.family.init(self.spec, self.g)]
        self.critic = make_critic(task, self.g).to(dev)
        self.opt = torch.optim.Adam([*self.params, *self.critic.parameters()], lr=s.lr, eps=s.adam_eps)
        self.env = make_train_env(task, s.n_envs)
        self.obs = self.env.reset(self.g)
        self.tracker = EpisodeTracker(s.n_envs)
        self.epoch, self.elapsed = 0, 0.0
        self.history: list[dict[str, Any]] = []

    @property
    def label(self) -> str:
        return f"PPO {self.task.label}"

    def policy(self, obs: torch.Tensor):
        return self.family.forward(tuple(self.params), obs, self.spec, None)

    def state_dict(self) -> dict[str, Any]:
        return {"settings": dataclasses.asdict(self.s), "params": [p.detach().clone() for p in self.params],
                "critic": self.critic.state_dict(), "opt": self.opt.state_dict(), "rng": self.g.get_state(),
                "env": self.env.get_state(), "obs": self.obs.clone(),
                "tracker": self.tracker.state(), "epoch": self.epoch, "elapsed": self.elapsed, "history": self.history}

    def load_state_dict(self, st: dict[str, Any]) -> None:
        # how often the policy is scored may change: a periodic evaluation plays copies of the policy on its own
        # generator and a frozen copy of the normaliser, so it never changes the training
        self.s = resumed_precision(self.s, self.auto_precision, st["settings"])
        check_resume_settings(st["settings"], dataclasses.asdict(self.s), defaults=field_defaults(PPOSettings),
                              changeable=frozenset({"eval_every"}))
        with torch.no_grad():
            for p, q in zip(self.params, st["params"]):
                p.copy_(q)
        self.critic.load_state_dict(st["critic"])
        self.opt.load_state_dict(st["opt"])
        self.g.set_state(st["rng"])
        self.env.set_state(st["env"])
        self.obs = st["obs"].clone()
        self.tracker.load(st["tracker"])
        self.epoch, self.elapsed, self.history = st["epoch"], st["elapsed"], list(st["history"])

    def epoch_step(self) -> dict[str, Any]:
        s, dev = self.s, self.device
        amp = autocast(s.precision, dev)
        with amp:
            roll, self.obs = collect_rollout(self.policy, self.critic, self.env, self.obs, s.n_steps, self.g,
                                             self.tracker, gamma=s.gamma, gae_lambda=s.gae_lambda,
                                             sample=self.family.policy.sample, reward_clip=s.reward_clip,
                                             reward_scale=s.reward_scale, device=dev)
        flat = roll.flat().to(dev)
        params = [*self.params, *self.critic.parameters()]

        def update(mb: torch.Tensor) -> dict[str, torch.Tensor]:
            obs = frames_for(flat.obs[mb], s.precision)  # gathered (and frames cast) once for the policy and the critic
            with amp:
                logp, entropy = self.family.policy.log_prob_entropy(self.policy(obs), flat.actions[mb])
                value = self.critic(obs).squeeze(-1).float()
            loss, st = clipped_surrogate(logp.float(), flat.logprobs[mb], flat.advantages[mb], entropy.float(),
                                         clip=s.clip, ent_coef=s.ent_coef)
            v_loss = 0.5 * (value - flat.returns[mb]).pow(2).mean()
            self.opt.zero_grad(set_to_none=True)
            (loss + s.vf_coef * v_loss).backward()
            torch.nn.utils.clip_grad_norm_(params, s.max_grad_norm)
            self.opt.step()
            return {**st, "v_loss": v_loss}

        row: dict[str, Any] = ppo_epochs(flat.logprobs.shape[0], policy_epochs=s.policy_epochs, minibatch=s.minibatch,
                                         permutation=lambda: torch.randperm(flat.logprobs.shape[0], generator=self.g).to(dev),
                                         update=update)
        row["train_return"] = self.tracker.mean
        return row

    def evaluate(self, n_copies: int, n_episodes: int, seed: int) -> dict[str, Any]:
        """``n_copies`` copies of the current policy, ``n_episodes`` episodes each, actions sampled, on the run's
        device with the episode generator there (as the evaluator's cells: a CUDA run draws other episodes)."""
        scores = self.scores(n_copies, n_episodes, seed).double().cpu().numpy()
        return {"n_learners": n_copies, "n_episodes": n_episodes, "seed": seed, **summarize(scores, seed=seed)}

    def scores(self, n_copies: int, n_episodes: int, seed: int) -> torch.Tensor:
        """:meth:`evaluate`'s scores, one per copy (the mean of its episodes)."""
        g = torch.Generator(device=self.device).manual_seed(cell_seeds(seed)[1])
        task = self.task
        extra: dict[str, Any] = {}
        with torch.no_grad():
            params = tuple(p.detach().expand(n_copies, *p.shape[1:]) for p in self.params)
            if task.action_space == "continuous":
                *mlp, log_std = params
                std = log_std[:1].exp().reshape(1, 1, -1)
                policy = task.impl.policy_copies(self.spec, tuple(mlp), n_copies)
                extra = {"sample": lambda mean, gen: mean + std * torch.randn(mean.shape, generator=gen,
                                                                              device=mean.device)}
                train_norm = self.env.norm  # None unless the family normalises observations (MuJoCo)
                if train_norm is not None:
                    from distillhub.envs.mujoco import RunningNorm

                    extra["norm"] = RunningNorm(task.obs_dim, train_norm.mean, train_norm.var, frozen=True)
            else:
                policy = task.impl.policy_copies(self.spec, params, n_copies)

            return score_policies(policy, task, n_copies, n_episodes, generator=g, device=self.device,
                                  max_steps=self.s.eval_max_steps or None, **extra)

    def checkpoint(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(self.checkpoint_path, self.state_dict())
        write_curves(self.out / "curves.csv", self.history)

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def run(self, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
        threads = torch.get_num_threads()  # start() sets the run's own; a notebook gets its setting back
        start(self, resume=resume)
        try:
            drive(self, total=self.s.epochs, desc=self.label, counter="epoch", step=self.epoch_step,
                  evaluate=lambda: self.evaluate(self.s.eval_learners, self.s.eval_episodes, SELECTION_SEED)["mean"],
                  postfix=lambda row: {"ret": f"{row['train_return']:.0f}"}, progress=progress)
            plot_curves(self.out / "curves.png", self.history, x="epoch", title=self.label)
            res = self.evaluate(self.s.final_learners, self.s.final_episodes, FINAL_SEED)
            write_run_summary(self, algorithm="ppo", result={"distribution": "ppo", **res},
                              datapoints=self.epoch * self.s.n_envs * self.s.n_steps, device=self.device)
            return res
        finally:
            self.env.close()
            torch.set_num_threads(threads)
