"""Batched rollouts: ``n`` policies x ``m`` episodes in one tensor, actions sampled."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple, cast

import torch

from distillhub.evaluate.guards import finite_policy
from distillhub.learners.sampling import gumbel_argmax, sample_actions

if TYPE_CHECKING:
    from distillhub.envs.protocols import BatchedEnv, PipelinedEnv
    from distillhub.tasks import Task

__all__ = [  # sample_actions: re-exported from distillhub.learners.sampling
    "Episodes", "Scores", "play_episodes", "play_policies", "run_episodes", "sample_actions", "score_policies",
]


class Episodes(NamedTuple):
    """What :func:`play_episodes` returns: one episode per slot of the env's ``[n, m]`` batch."""

    returns: torch.Tensor
    """Every slot's return, ``[n, m]``."""
    cut: torch.Tensor
    """Boolean, ``[n, m]``: the episodes the caller's ``max_steps`` ended, still running when they reached it (not
    ended by termination, nor earlier by the environment's own time limit). Their returns are partial."""


class Scores(NamedTuple):
    """What :func:`play_policies` returns."""

    means: torch.Tensor
    """Every policy's mean return, ``[n]`` (NaN for a policy that cannot act)."""
    truncated: torch.Tensor
    """Every policy's number of episodes that hit ``max_steps`` (long, ``[n]``; all 0 without ``max_steps``)."""


def run_episodes(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: BatchedEnv,
    generator: torch.Generator,
    *,
    on_step: Callable[[int, int], None] | None = None,
    compact_every: int = 25,
    sample: Callable[[torch.Tensor, torch.Generator], torch.Tensor] = sample_actions,
    policy_rows: Callable[[torch.Tensor, slice], torch.Tensor] | None = None,
) -> torch.Tensor:
    """The returns ``[n, m]`` of :func:`play_episodes` (which see)."""
    return play_episodes(policy, env, generator, on_step=on_step, compact_every=compact_every, sample=sample,
                         policy_rows=policy_rows).returns


def play_episodes(
    policy: Callable[[torch.Tensor], torch.Tensor],
    env: BatchedEnv,
    generator: torch.Generator,
    *,
    on_step: Callable[[int, int], None] | None = None,
    compact_every: int = 25,
    sample: Callable[[torch.Tensor, torch.Generator], torch.Tensor] = sample_actions,
    policy_rows: Callable[[torch.Tensor, slice], torch.Tensor] | None = None,
    max_steps: int | None = None,
) -> Episodes:
    """Run one episode in every slot of ``env`` (batch shape ``[n, m]``): the returns, and which episodes
    ``max_steps`` cut.

    ``policy`` maps observations ``[n, m, *obs]`` to logits ``[n, m, A]`` (row ``i`` is policy
    ``i``), which ``sample`` turns into actions (categorical by default). Episodes that finished keep earning nothing; the loop ends when all are done.
    Every ``compact_every`` steps the episodes of each row are reordered so the running ones
    come first (a learner's score is the mean over its episodes, so order is irrelevant) and the
    forward pass only sees the running columns. ``on_step(t, running)`` reports progress.

    An env with two or more emulator ``parts`` that step on their own (a :class:`~distillhub.envs.protocols.PipelinedEnv`,
    ``BatchedAtari``) is pipelined: one part's
    actions are computed while the other parts' emulators run (see ``_run_pipelined``). That needs
    the default ``sample`` and, where the parts are blocks of policies, ``policy_rows(obs, rows)``:
    the policies ``rows`` alone on their observations. The uniforms of a step are drawn for every slot
    at once, in the same order as the plain loop, so the returns are the same, bit for bit where a
    slot's logits do not depend on which other slots share the call (``CNNBatch.forward_rows``).

    ``max_steps`` is the cap ``env`` was built with, if the caller set one (None: the environment's own limit).
    Every slot's episode starts at the reset and none restarts (the :class:`~distillhub.envs.protocols.BatchedEnv`
    contract), so step ``t`` of the loop is step ``t`` of every running episode, and the episodes truncated at
    step ``max_steps`` are the ones the cap cut (``Episodes.cut``): not those that terminated, nor those the
    environment's own time limit ended earlier (one it ends at that same step counts: it did run into the cap).
    Counting them changes nothing else: not a generator draw, not a return.
    """
    parts = env.parts
    if len(parts) > 1 and sample is sample_actions and (policy_rows is not None or all(p.axis == 1 for p in parts)):
        return _run_pipelined(policy, policy_rows, cast("PipelinedEnv", env), generator, on_step,
                              max_steps)  # parts: pipelined
    if not env.supports_reorder:
        compact_every = 0
    obs = env.reset(generator)
    n, m = env.batch_shape
    returns = torch.zeros(n, m, device=env.device)
    cut = torch.zeros(n, m, dtype=torch.bool, device=env.device)
    width = m  # columns [0, width) may still be running in some row
    t = 0
    while True:
        if compact_every and t and t % compact_every == 0:
            order = torch.argsort(env.done.to(torch.int8), dim=1, stable=True)
            env.reorder(order)
            returns = returns.gather(1, order)
            cut = cut.gather(1, order)
            width = int((~env.done).sum(1).max())
            obs = env.observation()
            if width == 0:
                break
        elif not t and env.done.all():
            break
        logits = policy(obs[:, :width])
        actions = sample(logits, generator)
        if width < m:
            actions = torch.cat([actions, actions.new_zeros(n, m - width)], dim=1)
        obs, reward, _, truncated = env.step(actions)
        returns += reward
        t += 1
        if t == max_steps:
            cut |= truncated.to(cut.device)
        running = int((~env.done).sum())
        if on_step is not None:
            on_step(t, running)
        if running == 0:
            break
    return Episodes(returns, cut)


def _run_pipelined(policy, policy_rows, env: PipelinedEnv, generator: torch.Generator, on_step,
                   max_steps: int | None = None) -> Episodes:
    """``run_episodes`` over the emulator ``parts`` of ``env``, in this one thread: each part's actions
    are computed and sent in turn, so the CNN of one part runs while the other parts' emulators step
    in their C++ threads (``send`` returns at once; ``recv`` waits). Torch runs on one thread here,
    leaving the other cores to the emulators. The uniforms of step ``t`` are drawn for every slot at
    once by the first part to reach step ``t``: in order, exactly when the plain loop draws them, and
    dropped once every part is past them. A part stops once its episodes have all ended.
    ``on_step(t, running)`` is called once every part is past step ``t``; a part's slots truncated at its step
    ``max_steps`` are the ones the cap cut, as in the plain loop.
    """
    env.reset(generator)
    returns = torch.zeros(env.batch_shape, device=env.device)
    cut = torch.zeros(env.batch_shape, dtype=torch.bool, device=env.device)
    if env.done.all():
        return Episodes(returns, cut)
    parts = list(env.parts)
    uniforms: dict[int, torch.Tensor] = {}
    drawn = 0
    step = {id(p): 0 for p in parts}  # the steps each part has sent
    after: dict[int, dict[int, int]] = {id(p): {} for p in parts}  # part -> step -> its running slots after it
    reported = 0

    def launch(part) -> None:
        nonlocal drawn
        t = step[id(part)] = step[id(part)] + 1
        obs = env.part_observation(part)
        logits = policy(obs) if part.axis == 1 else policy_rows(obs, part.index[0])
        while drawn < t:
            drawn += 1
            uniforms[drawn] = torch.rand((*env.batch_shape, logits.shape[-1]), generator=generator,
                                         device=logits.device, dtype=logits.dtype)
        env.send(part, gumbel_argmax(logits, uniforms[t][part.index]))

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    in_flight = []
    try:
        for part in parts:
            if (~env.done[part.index]).any():
                launch(part)
                in_flight.append(part)
        while in_flight:
            part = in_flight.pop(0)
            _, reward, _, truncated = env.recv(part)
            returns[part.index] += reward
            if step[id(part)] == max_steps:
                cut[part.index] |= truncated.to(cut.device)
            running = int((~env.done[part.index]).sum())
            after[id(part)][step[id(part)]] = running
            if running:
                launch(part)
                in_flight.append(part)
            done_with = min((step[id(p)] - 1 for p in in_flight), default=drawn)  # every part is past this step
            for t in [t for t in uniforms if t <= done_with]:
                del uniforms[t]
            while reported < done_with:
                reported += 1
                counts = [a.pop(reported, 0) for a in after.values()]
                if on_step is not None:
                    on_step(reported, sum(counts))
    finally:
        torch.set_num_threads(threads)
        for part in in_flight:  # a failed policy: take the steps already sent, so the env stays usable
            with contextlib.suppress(Exception):  # the policy's error is the one to report
                env.recv(part)
    return Episodes(returns, cut)


def score_policies(
    policy: Callable[[torch.Tensor], torch.Tensor],
    task: Task,
    n_policies: int,
    n_episodes: int,
    *,
    generator: torch.Generator,
    device: torch.device | str = "cpu",
    on_step: Callable[[int, int], None] | None = None,
    max_steps: int | None = None,
    sample=None,
    norm=None,
) -> torch.Tensor:
    """Mean return of each of ``n_policies`` batched policies over ``n_episodes`` episodes each: the means of
    :func:`play_policies` (which see)."""
    return play_policies(policy, task, n_policies, n_episodes, generator=generator, device=device, on_step=on_step,
                         max_steps=max_steps, sample=sample, norm=norm).means


def play_policies(
    policy: Callable[[torch.Tensor], torch.Tensor],
    task: Task,
    n_policies: int,
    n_episodes: int,
    *,
    generator: torch.Generator,
    device: torch.device | str = "cpu",
    on_step: Callable[[int, int], None] | None = None,
    max_steps: int | None = None,
    sample=None,
    norm=None,
) -> Scores:
    """Mean return of each of ``n_policies`` batched policies over ``n_episodes`` episodes each, and how many of
    each one's episodes ``max_steps`` cut (see :func:`play_episodes`).

    ``policy`` maps ``[n_policies, B, *obs]`` observations to ``[n_policies, B, A]`` logits (or, with
    ``sample``, whatever ``sample`` turns into actions). A policy that outputs NaN or Inf at any step
    cannot act: its mean is NaN (see :func:`distillhub.evaluate.guards.finite_policy`).
    """
    env = task.batched_env((n_policies, n_episodes), device=device, max_steps=max_steps,
                           **({"norm": norm} if norm is not None else {}))
    policy, bad = finite_policy(policy, n_policies, device)
    try:
        played = play_episodes(policy, env, generator, on_step=on_step, max_steps=max_steps,
                               **({"sample": sample} if sample else {}))
    finally:
        env.close()
    means = played.returns.mean(dim=1)
    means = torch.where(bad.to(means.device), torch.full_like(means, float("nan")), means)
    return Scores(means, played.cut.sum(dim=1))
