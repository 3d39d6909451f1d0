"""The evaluator's guards: arguments checked, a cell's memory estimated before anything is allocated,
and learners that cannot act (non-finite parameters or logits) told apart from learners that scored.

A learner trained one step on a dataset of extreme (finite) values can end with NaN or Inf weights,
and a policy with NaN logits still "acts" (argmax picks some index), so without these checks a cell
of broken learners would report a score. Instead such a learner gets no score (NaN), is left out of
the cell's statistics, and the cell's note counts it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import torch

from distillhub.errors import DistillhubError
from distillhub.limits import check_count, check_memory, check_seed
from distillhub.tasks import Task

if TYPE_CHECKING:
    from distillhub.learners.protocols import Learners

__all__ = [
    "BOOKKEEPING_BYTES",
    "CHUNK_LEARNERS",
    "PROTOCOLS",
    "cell_bytes",
    "cell_size",
    "cell_what",
    "check_cell",
    "check_cell_args",
    "check_protocol",
    "finite_learners",
    "finite_policy",
    "nonfinite_note",
    "preflight",
    "preflight_random",
]

PROTOCOLS = ("v2", "v1")
"""Evaluation protocols (docs/protocol.md#evaluation), newest first: ``v2`` cuts a discrete-action cell's learners
into chunks of :data:`CHUNK_LEARNERS` that any number of workers run side by side with the same numbers; ``v1``
played them in as few chunks as ``max_envs`` allowed (one for a 100 x 100 cell), as results before v2 were made."""
CHUNK_LEARNERS = 25
"""Protocol v2: learners per chunk of a discrete-action cell (fewer where ``max_envs`` allows fewer)."""


def check_protocol(protocol: str) -> str:
    """``protocol`` if it is one of :data:`PROTOCOLS`, else one line naming them."""
    if protocol not in PROTOCOLS:
        raise DistillhubError(f"--protocol must be one of {', '.join(PROTOCOLS)}, got `{protocol}` "
                              "(v1 reproduces results made before the fixed chunks of v2)")
    return protocol


BOOKKEEPING_BYTES = 600
"""Python-side memory per learner of a cell: its spec object, its spec string in the result, its score."""



def check_cell_args(n_learners, n_episodes, seed, max_steps=None, *, learners: str = "n_learners",
                    episodes: str = "n_episodes") -> tuple[int, int, int, int | None]:
    """The counts and seed of a cell as ints, or a one-line error naming the bad one."""
    return (check_count(n_learners, learners), check_count(n_episodes, episodes), check_seed(seed),
            None if max_steps is None else check_count(max_steps, "max_steps"))


def cell_bytes(task: Task, *, n_learners: int, n_episodes: int, k: int, specs: Sequence | None = None,
               level: int = 0, chunk: int | None = None) -> float:
    """An upper estimate of the bytes a cell of ``n_learners`` x ``n_episodes`` allocates at its peak.

    ``specs``: the sampled learner specs (``None`` before sampling: only what the counts imply; ``[]``:
    no learners, the random agent); ``chunk``: learners trained and played at a time (default: all).
    Per learner at a time: its parameters five times over (initial stacks, the stacked copy, the
    gradient, the trained copy, one temporary) plus activations on the k instances; per episode slot:
    the environment (measured emulator/simulator sizes), the observation, activations and logits.
    """
    d, a = task.obs_dim, task.n_actions
    c = n_learners if chunk is None else min(n_learners, chunk)
    params: float = 0
    width = act = 0
    if specs:
        params, width, act = task.impl.learner_cost(task, specs, level)
    slot = task.impl.slot_bytes(task, width, bool(specs))
    return (n_learners * BOOKKEEPING_BYTES + c * (20.0 * params + 12.0 * k * act) + float(c) * n_episodes * slot
            + 12.0 * k * (d + a))


def check_cell(task: Task, what: str, **kwargs) -> None:
    """Refuse a cell whose :func:`cell_bytes` estimate is above the memory limit (``what`` names it)."""
    check_memory(cell_bytes(task, **kwargs), what)


def cell_size(dataset, task: Task, n_learners: int, n_episodes: int, max_envs: int, protocol: str = "v2") -> dict:
    """The :func:`cell_bytes` arguments of the evaluator's cell (learners at a time as it chunks them: under
    ``protocol`` v2 at most :data:`CHUNK_LEARNERS`, and never more than ``max_envs`` episodes at once)."""
    # continuous control plays every learner at once (one shared observation normaliser per cell)
    if task.action_space == "continuous":
        chunk = n_learners
    else:
        chunk = max(1, max_envs // n_episodes)
        if protocol != "v1":
            chunk = min(chunk, CHUNK_LEARNERS)
    level = (dataset.card.meta.get("encoder") or {}).get("level") or 0
    return {"n_learners": n_learners, "n_episodes": n_episodes, "k": dataset.k, "chunk": chunk, "level": int(level)}


def cell_what(dataset, dist, n_learners: int, n_episodes: int) -> str:
    return f"cell `{dataset.name}` / `{dist.name}` ({n_learners} learners x {n_episodes} episodes)"


def preflight(dataset, dist, *, n_learners: int, n_episodes: int, seed: int = 0, max_steps: int | None = None,
              max_envs: int = 20_000) -> None:
    """Every check :func:`~distillhub.evaluate.core.evaluate` makes before it allocates, for one cell:
    its arguments, then its memory from the counts and from the specs the distribution samples (drawn
    here from a throwaway generator: the sizes, not the learners, matter). Tables run this for every
    cell first, so the tenth cell's mistake does not surface after nine cells have run."""
    n_learners, n_episodes, seed, max_steps = check_cell_args(n_learners, n_episodes, seed, max_steps)
    task, what = dataset.task, cell_what(dataset, dist, n_learners, n_episodes)
    size = cell_size(dataset, task, n_learners, n_episodes, check_count(max_envs, "max_envs"))
    check_cell(task, what, **size)
    check_cell(task, what, specs=dist.sample(n_learners, torch.Generator().manual_seed(0)), **size)


def preflight_random(task: Task, *, n_agents: int, n_episodes: int, seed: int = 0) -> None:
    """:func:`preflight` for the random agent's cell (every episode at once)."""
    n_agents, n_episodes, seed, _ = check_cell_args(n_agents, n_episodes, seed, learners="n_agents")
    check_cell(task, f"the random agent on {task.label} ({n_agents} agents x {n_episodes} episodes)",
               n_learners=n_agents, n_episodes=n_episodes, k=0, specs=[])


def _rows_finite(params: Sequence[torch.Tensor]) -> torch.Tensor:
    """Per row (the first axis of every tensor of ``params``): are all its entries finite?"""
    rows = [torch.isfinite(p.reshape(p.shape[0], -1)).all(dim=1) for p in params]
    ok = rows[0]
    for f in rows[1:]:
        ok = ok & f
    return ok


def finite_learners(batch: Learners) -> torch.Tensor:
    """Per learner of a batch (in the batch's order): are all its parameters finite?"""
    return torch.cat([_rows_finite(stack) for stack in batch.param_stacks])


def finite_policy(policy: Callable[[torch.Tensor], torch.Tensor], n_policies: int,
                  device) -> tuple[Callable[[torch.Tensor], torch.Tensor], torch.Tensor]:
    """``policy`` that also records, per policy (row), whether any of its outputs was NaN or Inf, and
    hands zeros on in their place so the episodes stay well defined; returns ``(wrapped, bad)`` with
    ``bad`` a boolean ``[n_policies]`` tensor filled in as the episodes run."""
    bad = torch.zeros(n_policies, dtype=torch.bool, device=device)

    def checked(obs: torch.Tensor) -> torch.Tensor:
        out = policy(obs)
        finite = torch.isfinite(out)
        if out.shape[0] == n_policies and not bool(finite.all()):
            bad.logical_or_(~finite.reshape(n_policies, -1).all(dim=1).to(bad.device))
            out = torch.where(finite, out, torch.zeros((), dtype=out.dtype, device=out.device))
        return out

    return checked, bad


def nonfinite_note(scores: np.ndarray, n_bad_params: int) -> str:
    """The cell's note on learners without a score (NaN): how many, and why."""
    bad = int(np.isnan(scores).sum())
    if not bad:
        return ""
    why = []
    if n_bad_params:
        why.append(f"{n_bad_params} with NaN/Inf parameters after the SGD step")
    if bad - n_bad_params:
        why.append(f"{bad - n_bad_params} with NaN/Inf outputs in play")
    rest = ("no learner could act: the cell has no score" if bad == len(scores)
            else "left out of mean, std, IQM and CI")
    return (f"{bad} of {len(scores)} learners not finite ({', '.join(why)}; the dataset's values or inner lr "
            f"are too large for them): {rest}")
