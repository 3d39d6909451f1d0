"""Many PPO policies of different shapes trained at once in one batched N-D cart-pole.

Each policy is what ``distillhub rl cartpole --learner SPEC --seed SEED`` trains (the same algorithm as
:class:`distillhub.distill.ppo.PPORun`: its rollouts, GAE, clipped loss with log-softmax ratios, the
alpha_c-shaped critic with output gain 1, Adam, gradient-norm clipping, and its order of random draws),
but ``P`` of them share one :class:`~distillhub.envs.cartpole.BatchedNDCartPole` with ``P x n_envs``
slots. Policies of one exact shape (depth, width, activation) are one stack of weights ``[P_g, in, out]``
run by batched matmuls; the critics, all of one shape, are one stack; one backward pass and one Adam
step serve every policy (each policy's loss only reaches its own weights, and Adam is elementwise).

**Alone or in a batch, the same policy.** Every policy owns a generator seeded by its seed, and draws
from it exactly what a lone run draws, in the same order: the initialisation, each reset, each step's
action uniforms, each epoch's minibatch permutation. Every computation is per policy (its slice of a
batched matmul, its own rows of a reduction, its own gradient-norm clip), so with one torch thread a
policy trained inside a batch gets *bit for bit* the parameters and returns it gets trained alone
(``tests/test_fidelity.py`` checks this). With several threads a matmul's blocking can depend on the
batch, so :func:`train_policies` runs torch on one thread and parallelises across processes instead.
Against ``PPORun`` itself (``nn.Linear`` critic: ``addmm`` instead of ``baddbmm``) the same run agrees
to float rounding (about 1e-7 after one epoch), not bit for bit, and sampled actions make the two drift
apart over a long run, as two runs on two machines would.

**On a GPU** (``device="cuda"``) the weights, critics, forward passes and updates run there while the
environment, the generators and the action sampling stay on the CPU: the same draws in the same order,
with logits and values brought back each step, so a policy agrees with its CPU run to float rounding.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise

import torch

from distillhub.distill.common import clipped_surrogate, gae, ppo_epochs
from distillhub.envs.cartpole import BatchedNDCartPole
from distillhub.errors import UnsupportedTaskError
from distillhub.evaluate.core import cell_seeds
from distillhub.evaluate.rollout import gumbel_argmax, run_episodes
from distillhub.fidelity.ppo import Params, PolicyResult, PPOConfig, check_trainable, shape_key
from distillhub.learners.spec import HIDDEN_GAIN, LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward
from distillhub.limits import check_device
from distillhub.tasks import Task

__all__ = ["BatchedPPO", "train_policies"]


def _critic_init(obs_dim: int, g: torch.Generator, *, h: int = 64, L: int = 2) -> Params:
    """``distill.common.mlp_critic``'s weights from the same draws (``[in, out]`` layout, biases 0).

    The value head gets a second, all-zero output column that nothing reads (its gradient is exactly 0,
    so Adam leaves it at 0): CPU BLAS computes a one-column product as a matrix-vector product whose
    rounding depends on how many matrices the batch holds, a two-column one does not."""
    widths = [obs_dim] + [h] * L + [1]
    out: list[torch.Tensor] = []
    for i, (a, b) in enumerate(pairwise(widths)):
        w = torch.empty(b, a)
        torch.nn.init.orthogonal_(w, gain=1.0 if i == len(widths) - 2 else HIDDEN_GAIN, generator=g)
        out += [w.T.contiguous(), torch.zeros(b)]
    out[-2] = torch.cat([out[-2], torch.zeros(h, 1)], dim=1)
    out[-1] = torch.zeros(2)
    return tuple(out)


class _RowSeededCartPole(BatchedNDCartPole):
    """A ``[P, E]`` batched cart-pole whose row ``i`` restarts from draws of generator ``i`` alone (what a
    lone ``[E]`` env with that generator draws), so no policy's episodes depend on another's."""

    supports_reorder = False  # the evaluator's compaction would tie a row's draws to the other rows

    def __init__(self, dims: int, generators: Sequence[torch.Generator], n_envs: int, **kw) -> None:
        super().__init__(dims, (len(generators), n_envs), **kw)
        self.generators = list(generators)

    def _fresh(self) -> torch.Tensor:
        shape = self.state.shape[1:]
        return torch.stack([torch.rand(shape, generator=g, dtype=torch.float64) for g in self.generators]) * 0.1 - 0.05

    def reset(self, generator=None) -> torch.Tensor:
        return self.reset_done(torch.ones_like(self.done), generator)

    def reset_done(self, mask: torch.Tensor, generator=None) -> torch.Tensor:
        fresh = self._fresh()  # drawn every step, as BatchedNDCartPole.reset_done draws
        self.state = torch.where(mask[..., None, None], fresh, self.state)
        self.steps = torch.where(mask, 0, self.steps)
        self.done = self.done & ~mask
        return self.observation()


@dataclass
class _Group:
    """Policies of one shape: rows ``rows`` of the batch, one stack of weights."""

    rows: slice
    act: str
    params: list[torch.Tensor]


class BatchedPPO:
    """``members`` (spec, seed) PPO policies on ``task``, trained together (see the module docstring)."""

    def __init__(self, task: Task, members: Sequence[tuple[LearnerSpec, int]], config: PPOConfig | None = None, *,
                 device: str | torch.device = "cpu") -> None:
        self.device = dev = check_device(device)
        check_trainable(task)
        config = config or PPOConfig()
        if not members:
            raise ValueError("BatchedPPO needs at least one policy")
        for spec, _ in members:
            if spec.family != "mlp":
                raise UnsupportedTaskError(f"`{spec}` is not an MLP learner; cart-pole policies are MLPs")
        self.task, self.c = task, config
        # rows ordered by shape so each group is a contiguous block; self.index[i] is member i's row
        by_shape: dict[tuple, list[int]] = defaultdict(list)
        for i, (spec, _) in enumerate(members):
            by_shape[shape_key(spec)].append(i)
        order = [i for key in sorted(by_shape) for i in by_shape[key]]
        self.members = [members[i] for i in order]
        self.index = {i: row for row, i in enumerate(order)}
        self.P = len(self.members)
        self.gens = [torch.Generator().manual_seed(int(seed)) for _, seed in self.members]
        policy_params, critic_params = [], []
        for (spec, _), g in zip(self.members, self.gens):  # PPORun's order of draws: policy, critic, env
            policy_params.append(MLPStack.init([spec], task.obs_dim, task.n_actions, g).params)
            critic_params.append(_critic_init(task.obs_dim, g))
        self.groups: list[_Group] = []
        start = 0
        for key in sorted(by_shape):
            n = len(by_shape[key])
            rows = slice(start, start + n)
            stacked = [torch.cat([policy_params[r][j] for r in range(rows.start, rows.stop)]).to(dev).requires_grad_()
                       for j in range(len(policy_params[start]))]
            self.groups.append(_Group(rows, key[2], stacked))
            start += n
        self.critic = [torch.stack([c[j] for c in critic_params]).to(dev).requires_grad_() for j in range(6)]
        self.opt = torch.optim.Adam([p for gr in self.groups for p in gr.params] + self.critic, lr=config.lr,
                                    eps=config.adam_eps)
        self.env = _RowSeededCartPole(task.env_kwargs["dims"], self.gens, config.n_envs)
        self.obs = self.env.reset()
        self.running = torch.zeros(self.P, config.n_envs)
        self.epoch = 0
        self.curves: list[torch.Tensor] = []
        self.diagnostics: list[dict[str, float]] = []
        """Each epoch's update diagnostics (pg_loss, v_loss, entropy, approx_kl, clipfrac: means over the policies)."""

    # ------------------------------------------------------------------ networks
    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        """``[P, B, obs]`` (row ``i`` for policy ``i``) to ``[P, B, A]``."""
        return torch.cat([mlp_forward(tuple(g.params), obs[g.rows], g.act) for g in self.groups])

    def values(self, obs: torch.Tensor) -> torch.Tensor:
        return mlp_forward(tuple(self.critic), obs, "tanh")[..., 0]

    def _uniforms(self, shape: tuple[int, ...]) -> torch.Tensor:
        return torch.stack([torch.rand(shape, generator=g) for g in self.gens])

    # ------------------------------------------------------------------ one PPO iteration
    @torch.no_grad()
    def _rollout(self):
        c, P, E = self.c, self.P, self.c.n_envs
        T = c.n_steps
        obs_buf = torch.empty(T, P, E, self.task.obs_dim)
        act_buf = torch.empty(T, P, E, dtype=torch.long)
        logp_buf, rew_buf, done_buf, val_buf = (torch.empty(T, P, E) for _ in range(4))
        boot_buf = torch.zeros(T, P, E)
        ended_sum, ended_n = torch.zeros(P), torch.zeros(P)
        obs, dev = self.obs, self.device
        for t in range(T):
            x = obs.to(dev)
            out, value = self.logits(x).cpu(), self.values(x).cpu()  # sampled on the CPU, from each policy's own
            action = gumbel_argmax(out, self._uniforms((E, self.task.n_actions)))
            logp = torch.log_softmax(out, -1).gather(-1, action[..., None]).squeeze(-1)
            obs_buf[t], act_buf[t], logp_buf[t], val_buf[t] = obs, action, logp, value
            next_obs, reward, terminated, truncated = self.env.step(action)
            done = terminated | truncated
            if truncated.any():
                boot_buf[t] = torch.where(truncated, self.values(next_obs.to(dev)).cpu(), 0.0)
            rew_buf[t], done_buf[t] = reward, done.float()
            self.running += reward
            ended_sum += (self.running * done).sum(1)
            ended_n += done.sum(1)
            self.running[done] = 0.0
            obs = self.env.reset_done(done)
        self.obs = obs
        adv, ret = gae(rew_buf, val_buf, done_buf, boot_buf, self.values(obs.to(dev)).cpu(), gamma=c.gamma,
                       gae_lambda=c.gae_lambda)
        self.curves.append(torch.where(ended_n > 0, ended_sum / ended_n.clamp(min=1), float("nan")))

        def flat(x: torch.Tensor) -> torch.Tensor:  # [T, P, E, ...] -> [P, T * E, ...], row t * E + e
            return x.transpose(0, 1).reshape(P, T * E, *x.shape[3:]).to(dev)

        return flat(obs_buf), flat(act_buf), flat(logp_buf), flat(adv), flat(ret)

    def _update(self, obs, actions, old_logp, adv, ret, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        """One minibatch of every policy (``idx`` ``[P, B]``, each row its own), each with its own loss, clipped
        gradient and step; the diagnostics averaged over the policies."""
        c = self.c
        rows = torch.arange(self.P, device=self.device)[:, None]
        o, a = obs[rows, idx], actions[rows, idx]
        logp_all = torch.log_softmax(self.logits(o), -1)
        logp = logp_all.gather(-1, a[..., None]).squeeze(-1)
        entropy = -(logp_all.exp() * logp_all).sum(-1).mean(-1)
        loss, st = clipped_surrogate(logp, old_logp[rows, idx], adv[rows, idx], entropy, clip=c.clip, ent_coef=c.ent_coef)
        v_loss = 0.5 * (self.values(o) - ret[rows, idx]).pow(2).mean(-1)
        loss = loss + c.vf_coef * v_loss  # [P]: each policy's own loss
        self.opt.zero_grad(set_to_none=True)
        loss.sum().backward()
        self._clip_grads()
        self.opt.step()
        return {k: v.mean() for k, v in {**st, "v_loss": v_loss.detach()}.items()}

    @torch.no_grad()
    def _clip_grads(self) -> None:
        """``clip_grad_norm_`` per policy over its own weights and critic (as one PPORun clips its own)."""
        # c_norms [P, 6]; every weight has its gradient here (after backward), hence the ignores
        c_norms = torch.stack([p.grad.flatten(1).norm(dim=1) for p in self.critic], dim=1)  # type: ignore[union-attr]
        coef = torch.empty(self.P, device=self.device)
        for g in self.groups:
            own = torch.stack([p.grad.flatten(1).norm(dim=1) for p in g.params], dim=1)  # type: ignore[union-attr]
            norms = torch.cat([own, c_norms[g.rows]], dim=1)
            coef[g.rows] = torch.clamp(self.c.max_grad_norm / (norms.norm(dim=1) + 1e-6), max=1.0)
        for g in self.groups:
            for p in g.params:
                p.grad.mul_(coef[g.rows].reshape(-1, *[1] * (p.dim() - 1)))  # type: ignore[union-attr]
        for p in self.critic:
            p.grad.mul_(coef.reshape(-1, *[1] * (p.dim() - 1)))  # type: ignore[union-attr]

    def epoch_step(self) -> dict[str, float]:
        """One rollout of every policy and ``policy_epochs`` passes of minibatch updates; the update's
        diagnostics (:data:`~distillhub.distill.common.DIAGNOSTICS`, averaged over the policies), also kept in
        :attr:`diagnostics`."""
        c = self.c
        obs, actions, logp, adv, ret = self._rollout()
        n = obs.shape[1]
        row = ppo_epochs(n, policy_epochs=c.policy_epochs, minibatch=c.minibatch,
                         permutation=lambda: torch.stack([torch.randperm(n, generator=g) for g in self.gens]).to(self.device),
                         update=lambda mb: self._update(obs, actions, logp, adv, ret, mb))
        self.diagnostics.append(row)
        self.epoch += 1
        return row

    # ------------------------------------------------------------------ results
    def policy_params(self, row: int) -> Params:
        """Policy ``row``'s weights (``MLPStack`` layout, a batch of one), on the CPU."""
        for g in self.groups:
            if g.rows.start <= row < g.rows.stop:
                i = row - g.rows.start
                return tuple(p[i : i + 1].detach().cpu().clone() for p in g.params)
        raise IndexError(row)

    @torch.no_grad()
    def score(self, n_episodes: int) -> torch.Tensor:
        """Every policy's return in each of ``n_episodes`` episodes (``[P, n_episodes]``), actions sampled,
        episodes capped by the environment's own limit: the evaluator's protocol, with policy ``i``'s
        episodes drawn from the generator ``cell_seeds(seed_i)[1]`` alone."""
        gens = [torch.Generator().manual_seed(cell_seeds(int(seed))[1]) for _, seed in self.members]
        env = _RowSeededCartPole(self.task.env_kwargs["dims"], gens, n_episodes)

        def sample(logits: torch.Tensor, _generator) -> torch.Tensor:
            return gumbel_argmax(logits, torch.stack([torch.rand(logits.shape[1:], generator=g) for g in gens]))

        def logits(obs: torch.Tensor) -> torch.Tensor:  # the env and the sampling on the CPU, the policies on device
            return self.logits(obs.to(self.device)).cpu()

        # no shared generator: the env and ``sample`` draw from each row's own
        return run_episodes(logits, env, None, sample=sample)  # type: ignore[arg-type]


def train_policies(task: Task, members: Sequence[tuple[LearnerSpec, int]], *, env_steps: int,
                   config: PPOConfig | None = None, episodes: int = 20, keep_params: bool = False,
                   on_epoch: Callable[[int, int], None] | None = None,
                   device: str | torch.device = "cpu") -> list[PolicyResult]:
    """Train ``members`` (spec, seed) for ``env_steps`` environment steps each (rounded up to whole
    rollouts) in one batch, score each over ``episodes`` episodes, and return one result per member in
    the order given. Runs torch on one thread (see the module docstring); ``on_epoch(done, total)``;
    ``device`` is where the networks train (see :class:`BatchedPPO`)."""
    config = config or PPOConfig()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        start = time.perf_counter()
        run = BatchedPPO(task, members, config, device=device)
        epochs = config.epochs_for(env_steps)
        for e in range(epochs):
            run.epoch_step()
            if on_epoch is not None:
                on_epoch(e + 1, epochs)
        returns = run.score(episodes)
        seconds = (time.perf_counter() - start) / len(members)
        curves = torch.stack(run.curves, dim=1)  # [P, epochs]
        out = []
        for i, (spec, seed) in enumerate(members):
            row = run.index[i]
            out.append(PolicyResult(spec, int(seed), float(returns[row].double().mean()),
                                    returns[row].tolist(), curves[row].tolist(), epochs * config.rollout_steps,
                                    seconds, run.policy_params(row) if keep_params else None))
        return out
    finally:
        torch.set_num_threads(threads)
