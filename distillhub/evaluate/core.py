"""The evaluator (docs/protocol.md#evaluation): sample learners, train them one step, score them in batch."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import torch

from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError
from distillhub.evaluate.guards import (
    cell_size,
    cell_what,
    check_cell,
    check_cell_args,
    check_protocol,
    finite_learners,
    nonfinite_note,
    preflight_random,
)
from distillhub.evaluate.obsnorm import OBS_NORMS, ObsNorm, check_obs_norm
from distillhub.evaluate.play import play_dtype, play_task, scoring_task
from distillhub.evaluate.rollout import play_policies, score_policies
from distillhub.evaluate.stats import summarize
from distillhub.executors.base import Executor, Job
from distillhub.learners.distributions import Distribution, get_distribution
from distillhub.learners.stack import LearnerBatch
from distillhub.limits import check_count
from distillhub.precision import PRECISIONS
from distillhub.tasks import Task

__all__ = [
    "OBS_NORMS",
    "PRECISIONS",
    "RANDOM_AGENT",
    "CellPlan",
    "CellResult",
    "ChunkResult",
    "cell_seeds",
    "chunk_seeds",
    "chunk_threads",
    "evaluate",
    "evaluate_random",
    "plan_cell",
    "play_dtype",
    "play_task",
    "run_cells",
    "run_chunk",
    "score_policies",
    "scoring_task",
    "truncation_note",
]

RANDOM_AGENT = "random-agent"
_CHUNK_THREADS: ContextVar[int] = ContextVar("chunk_threads", default=1)


@contextlib.contextmanager
def chunk_threads(n: int) -> Iterator[None]:
    """Inside this context each chunk runs torch on ``n`` threads (0: the process's own count); outside it,
    on one (a cell's chunks run side by side, one per core: see the executors)."""
    token = _CHUNK_THREADS.set(n)
    try:
        yield
    finally:
        _CHUNK_THREADS.reset(token)
"""torch threads a chunk runs on (0: the process's setting). One: the learners' tensors are small, and on
a shared machine OpenMP threads spinning at barriers make two threads slower than one (measured by
``benchmarks/bench_eval.py --load N``); a value of 0 is there for that benchmark."""


@dataclass
class CellResult:
    """One (dataset, distribution) cell: every learner's score and their statistics."""

    dataset: str
    distribution: str
    n_learners: int
    n_episodes: int
    seed: int
    scores: np.ndarray
    seconds: float
    device: str
    specs: list[str] = field(default_factory=list)
    note: str = ""
    """The cell's caveats (learners that could not act, the observation statistics' method, ...); :meth:`row`
    adds :attr:`truncation_note`."""
    truncated: np.ndarray | None = None
    """Every learner's number of episodes that hit ``max_steps`` (in spec order; None: none did)."""
    max_steps: int | None = None
    """The cap the episodes were played with (None: the environment's own limit)."""

    @property
    def stats(self) -> dict[str, float]:
        return summarize(self.scores, seed=self.seed)

    @property
    def n_truncated(self) -> int:
        """Episodes, over all learners, that ``max_steps`` cut: their returns are partial."""
        return 0 if self.truncated is None else int(self.truncated.sum())

    @property
    def truncation_note(self) -> str:
        """``12 of 100 episodes hit --max-steps 50 (...)``, or ``""`` where none did."""
        return truncation_note(self.n_truncated, self.n_learners * self.n_episodes, self.max_steps)

    def row(self) -> dict[str, Any]:
        s = self.stats
        note = "; ".join(n for n in (self.note, self.truncation_note) if n)
        return {
            "dataset": self.dataset, "distribution": self.distribution, "n_learners": self.n_learners,
            "n_episodes": self.n_episodes, "seed": self.seed, **s, "seconds": round(self.seconds, 3),
            "device": self.device, "truncated": self.n_truncated, "note": note,
        }


def truncation_note(n_truncated: int, n_total: int, max_steps: int | None) -> str:
    """What a table says of the episodes ``max_steps`` cut: nothing where none was, else how many of how many
    (an Atari game cut at 50 steps scores 0.0 +- 0.0, which only this line explains)."""
    if not n_truncated or max_steps is None:
        return ""
    return (f"{n_truncated} of {n_total} episodes hit --max-steps {max_steps} (scores of truncated episodes are "
            f"partial: their returns stop at step {max_steps})")


def cell_seeds(seed: int) -> tuple[int, int]:
    """Independent seeds for learner initialisation and for episodes, derived from one seed."""
    a, b = np.random.SeedSequence(seed).generate_state(2, dtype=np.uint64)
    return int(a) & (2**63 - 1), int(b) & (2**63 - 1)


def _device(device: str | torch.device | None) -> torch.device:
    if device in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    from distillhub.limits import check_device

    dev = check_device(device)  # one line for `bogus`, `meta`, or cuda where there is none
    return dev


def evaluate(
    dataset: Dataset,
    distribution: str | Distribution = "lambda",
    *,
    n_learners: int = 100,
    n_episodes: int = 100,
    seed: int = 0,
    device: str | torch.device | None = "cpu",
    max_envs: int = 20_000,
    on_step: Callable[[int, int], None] | None = None,
    max_steps: int | None = None,
    obs_norm: str | ObsNorm = "auto",
    warmup_steps: int = 1000,
    env: str | Task | None = None,
    precision: str = "float32",
    pipeline: str | None = None,
    executor: str | Executor | None = None,
    protocol: str = "v2",
) -> CellResult:
    """Score ``n_learners`` learners from ``distribution``, each trained one step on ``dataset``.

    Learners are initialised on the CPU from a generator seeded by ``seed`` (so a seed means the
    same learners on every device), trained together, and each runs ``n_episodes`` episodes with
    sampled actions. Learners are processed in chunks of at most 25 learners (``protocol`` v2; v1: as many as
    ``max_envs`` episodes at a time allow) and ``max_envs`` episodes at a time; the
    first chunk continues the cell's generators and chunk ``c`` draws from seeds derived from ``(seed,
    c)`` (:func:`chunk_seeds`), so the chunks can run anywhere, in any order, and a cell's scores depend
    only on its settings. ``executor`` runs the chunks (``local``, ``ray`` or an
    :class:`~distillhub.executors.Executor`; default: here, in order). Each chunk runs on one torch thread.
    ``env`` names the environment to score in; it must be the dataset's own (see :func:`scoring_task`).
    ``precision`` is the dtype the trained learners play in: ``float32``, or ``bfloat16`` for Atari
    (training stays float32; see ``CNNBatch.cast`` for how little the action probabilities move).
    ``pipeline`` plays an Atari dataset on another preprocessing pipeline than its card's (see
    :func:`play_task`). ``obs_norm`` says where a MuJoCo dataset's observation statistics come from:
    ``auto`` (the dataset's), ``dataset``, ``warmup``, ``fixed-point`` or an object such as
    ``FixedPoint(tol=1e-3)`` (see :mod:`distillhub.evaluate.obsnorm`); ``warmup_steps`` is the warm-up's
    length for the named methods. Before anything is allocated the cell's memory is estimated and
    refused above the limit (:mod:`distillhub.limits`); learners left with NaN or Inf parameters or
    outputs get no score (NaN), are left out of the statistics, and the note counts them.
    """
    plan = plan_cell(dataset, distribution, n_learners=n_learners, n_episodes=n_episodes, seed=seed, device=device,
                     max_envs=max_envs, max_steps=max_steps, obs_norm=obs_norm, warmup_steps=warmup_steps, env=env,
                     precision=precision, pipeline=pipeline, protocol=protocol)
    start = time.perf_counter()
    if executor is None:
        parts = [run_chunk(plan, i, on_step=on_step) for i in range(plan.n_chunks)]
    else:
        from distillhub.executors import get_executor

        parts = get_executor(executor).run(plan.jobs(), desc=f"{dataset.name} / {plan.dist_name}", unit="chunk")
    return plan.finish(parts, time.perf_counter() - start)


def chunk_seeds(seed: int, index: int) -> tuple[int, int]:
    """Seeds of learner initialisation and of episodes for chunk ``index`` >= 1 of a cell seeded ``seed``
    (chunk 0 continues the cell's own generators, so a cell of one chunk is what it always was)."""
    a, b = np.random.SeedSequence([seed, index]).generate_state(2, dtype=np.uint64)
    return int(a) & (2**63 - 1), int(b) & (2**63 - 1)


@dataclass
class CellPlan:
    """One cell, checked and with its learners drawn, cut into chunks that run independently
    (:func:`run_chunk`), anywhere: each chunk's generators come from the plan alone."""

    dataset: Dataset
    task: Task
    """The task the learners play (the dataset's own, or its Atari game on another pipeline)."""
    dist_name: str
    dist_note: str
    specs: list
    n_episodes: int
    seed: int
    device: torch.device
    precision: str
    max_steps: int | None
    chunk: int
    """Learners per chunk (continuous control: every learner, one shared observation normaliser)."""
    init_state: torch.Tensor
    """The initialisation generator's state once the specs are drawn: chunk 0 continues from it."""
    obs_norm: Any = "auto"
    warmup_steps: int = 1000
    protocol: str = "v2"

    @property
    def n_learners(self) -> int:
        return len(self.specs)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_learners // self.chunk)

    def jobs(self) -> list[Job]:
        """One :class:`~distillhub.executors.Job` per chunk, for an executor."""
        return [Job(run_chunk, (self, i), label=f"{self.dataset.name} / {self.dist_name} chunk {i + 1}/{self.n_chunks}",
                    report="report", num_gpus=1.0 if self.device.type == "cuda" else 0.0)
                for i in range(self.n_chunks)]

    def finish(self, parts: list[ChunkResult], seconds: float | None = None) -> CellResult:
        """The cell's result from its chunks' results, in chunk order; ``seconds`` defaults to the chunks' own."""
        if seconds is None:
            seconds = sum(p.seconds for p in parts)
        scores = torch.cat([p[0] for p in parts]).double().numpy()
        n_bad = sum(p[1] for p in parts)
        continuous = self.task.action_space == "continuous"  # its note is the statistics' method
        notes = [self.dist_note * (not continuous), *(p[2] for p in parts[:1]), nonfinite_note(scores, n_bad)]
        if self.precision != "float32":
            notes.insert(1, f"learners play in {self.precision} (trained in float32)")
        if self.task is not self.dataset.task and self.task.env_kwargs.get("pipeline"):
            notes.append(f"played on the {self.task.env_kwargs['pipeline']} pipeline; the dataset was made with "
                         f"{self.dataset.task.env_kwargs.get('pipeline', 'ale-vector')}")
        if self.n_chunks > 1:
            notes.append(f"protocol {self.protocol}: {self.n_chunks} chunks of {self.chunk} learners")
        truncated = torch.cat([p.truncated for p in parts]).numpy()
        return CellResult(self.dataset.name, self.dist_name, self.n_learners, self.n_episodes, self.seed, scores,
                          seconds, str(self.device), [str(s) for s in self.specs], "; ".join(n for n in notes if n),
                          truncated, self.max_steps)


def plan_cell(dataset: Dataset, distribution: str | Distribution = "lambda", *, n_learners: int = 100,
              n_episodes: int = 100, seed: int = 0, device: str | torch.device | None = "cpu", max_envs: int = 20_000,
              max_steps: int | None = None, obs_norm: str | ObsNorm = "auto", warmup_steps: int = 1000,
              env: str | Task | None = None, precision: str = "float32", pipeline: str | None = None,
              protocol: str = "v2") -> CellPlan:
    """Every check of :func:`evaluate`, then the cell's learners drawn and its chunks laid out (``protocol``:
    see :data:`~distillhub.evaluate.guards.PROTOCOLS`)."""
    n_learners, n_episodes, seed, max_steps = check_cell_args(n_learners, n_episodes, seed, max_steps)
    max_envs = check_count(max_envs, "max_envs")
    check_protocol(protocol)
    scoring_task(dataset, env)
    check_obs_norm(obs_norm, dataset)
    dtype = play_dtype(precision, dataset)
    task = play_task(dataset, pipeline)
    dist = get_distribution(distribution) if isinstance(distribution, str) else distribution
    dev = _device(device)
    init_seed, _ = cell_seeds(seed)
    g_init = torch.Generator().manual_seed(init_seed)
    what, size = cell_what(dataset, dist, n_learners, n_episodes), cell_size(dataset, task, n_learners, n_episodes, max_envs,
                                                                                  protocol)
    check_cell(task, what, **size)  # the counts alone, before sampling a spec per learner
    specs = dist.sample(n_learners, g_init)
    check_cell(task, what, specs=specs, **size)  # the learners' own sizes (h = 10^9 is refused here)
    if task.impl.learner_arch == "mlp" and any(s.family == "nature_cnn" for s in specs):
        raise DistillhubError(f"`{dist.name}` samples nature_cnn learners (alpha_a, the Atari CNN); `{dataset.name}` is a "
                              f"{task.family} dataset, whose learners are MLPs: use an mlp(...) spec")
    return CellPlan(dataset, task, dist.name, dist.note, specs, n_episodes, seed, dev, precision if dtype != torch.float32
                    else "float32", max_steps, size["chunk"], g_init.get_state(), obs_norm, warmup_steps, protocol)


def run_cells(cells: Sequence[CellPlan | Job], executor: str | Executor | None = None, *, progress: bool = False,
              desc: str = "evaluating") -> list[CellResult]:
    """Every cell's result, in order: a :class:`~distillhub.evaluate.core.CellPlan`'s chunks, or a job that
    returns a whole :class:`~distillhub.evaluate.core.CellResult` (the random agent), all handed to the
    executor as one list, so that Ray runs chunks of different cells at once."""
    from distillhub.executors import get_executor

    jobs: list[Job] = []
    spans = []
    for cell in cells:
        part = cell.jobs() if isinstance(cell, CellPlan) else [cell]
        spans.append((len(jobs), len(jobs) + len(part)))
        jobs += part
    out = get_executor(executor).run(jobs, desc=desc, unit="chunk", progress=progress)
    return [cell.finish(out[a:b]) if isinstance(cell, CellPlan) else out[a] for cell, (a, b) in zip(cells, spans, strict=True)]


class ChunkResult(NamedTuple):
    """What :func:`run_chunk` returns for one chunk of a cell."""

    scores: torch.Tensor
    """Every learner's mean return, in spec order; NaN for a learner without a finite score."""
    n_bad: int
    """Learners without a finite score."""
    note: str
    """The observation statistics' method on MuJoCo; empty elsewhere."""
    seconds: float
    truncated: torch.Tensor
    """Every learner's number of episodes that hit ``max_steps``, in spec order (long; zeros without it)."""


def run_chunk(plan: CellPlan, index: int, *, on_step: Callable[[int, int], None] | None = None,
              report: Callable[[str], None] | None = None) -> ChunkResult:
    """Chunk ``index`` of ``plan``: its learners initialised, trained one step and scored, on one torch
    thread (whatever runs it: the results do not depend on the machine's load or core count)."""
    if on_step is None and report is not None:
        def on_step(t: int, running: int) -> None:
            if t % 25 == 0:
                report(f"step {t}, {running} episodes running")
    lo = index * plan.chunk
    specs = plan.specs[lo : lo + plan.chunk]
    g_init = torch.Generator()
    if index == 0:
        g_init.set_state(plan.init_state)
        episode_seed = cell_seeds(plan.seed)[1]
    else:
        init_seed, episode_seed = chunk_seeds(plan.seed, index)
        g_init.manual_seed(init_seed)
    g_ep = torch.Generator(device=plan.device).manual_seed(episode_seed)
    threads = torch.get_num_threads()
    torch.set_num_threads(_CHUNK_THREADS.get() or threads)
    start = time.perf_counter()
    try:
        play = _gaussian_chunk if plan.task.action_space == "continuous" else _discrete_chunk
        scores, n_bad, note, truncated = play(plan, specs, g_init, g_ep, on_step)
        return ChunkResult(scores, n_bad, note, time.perf_counter() - start, truncated)
    finally:
        torch.set_num_threads(threads)


def _discrete_chunk(plan: CellPlan, specs: list, g_init: torch.Generator, g_ep: torch.Generator,
                    on_step) -> tuple[torch.Tensor, int, str, torch.Tensor]:
    batch = plan.task.impl.learner_batch(plan.dataset, specs, g_init, plan.device)
    trained = plan.dataset.train(batch)
    ok = finite_learners(trained)  # stack order, as the scores
    if plan.precision != "float32":
        trained = trained.cast(PRECISIONS[plan.precision])
    with torch.no_grad():
        s, cut = play_policies(trained.forward, plan.task, len(specs), plan.n_episodes, generator=g_ep,
                               device=plan.device, on_step=on_step, max_steps=plan.max_steps)
    s = torch.where(ok.to(s.device), s, torch.full_like(s, float("nan")))
    return trained.unsort(s).cpu(), int((~ok).sum()), "", trained.unsort(cut).cpu()


def _gaussian_chunk(plan: CellPlan, specs: list, g_init: torch.Generator, g_ep: torch.Generator,
                    on_step) -> tuple[torch.Tensor, int, str, torch.Tensor]:
    """Continuous control: Gaussian learners (MLP mean + state-independent log-std), actions sampled
    from Normal(mean, exp(log_std)) and clipped to the action bounds. Where the family normalises
    observations (MuJoCo), the statistics come from ``obs_norm`` (see :mod:`distillhub.evaluate.obsnorm`),
    computed after the learners are trained (the warm-up and fixed-point estimates play them) and frozen
    while they are scored."""
    from distillhub.evaluate.obsnorm import LearnerPlay, get_obs_norm

    dataset, task, device = plan.dataset, plan.task, plan.device
    method = (get_obs_norm(plan.obs_norm, dataset, warmup_steps=plan.warmup_steps)
              if task.impl.normalises_observations else None)
    n = len(specs)
    batch = dataset.train(LearnerBatch.init(specs, task.obs_dim, task.n_actions, g_init, device=device))
    y_ls = dataset.extras.get("y_logstd", torch.zeros(1, task.n_actions)).to(device)
    lr = dataset.inner_lr.to(device)
    # one SGD step of log_std (initialised to 0) on MSE(log_std, y_logstd): d/dls = 2 (ls - y) / A
    log_std = 0.0 - lr * 2.0 * (0.0 - y_ls) / y_ls.numel()  # every learner's log-std starts at 0: all equal
    std = log_std.exp().reshape(1, 1, -1)

    def gaussian(mean: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        return mean + std * torch.randn(mean.shape, generator=g, device=mean.device)

    with torch.no_grad():
        play = LearnerPlay(task, batch.forward, gaussian, n, plan.seed, device, g_ep)
        norm, note = method.norm(dataset, play) if method is not None else (None, "")
        s, cut = play_policies(batch.forward, task, n, plan.n_episodes, generator=g_ep, device=device,
                               max_steps=plan.max_steps, sample=gaussian, norm=norm, on_step=on_step)
    ok = finite_learners(batch) & bool(torch.isfinite(std).all())  # one shared std: all or none
    s = torch.where(ok.to(s.device), s, torch.full_like(s, float("nan")))
    return batch.unsort(s).cpu(), int((~ok).sum()), note, batch.unsort(cut).cpu()


def evaluate_random(
    task: Task,
    *,
    n_agents: int = 100,
    n_episodes: int = 100,
    seed: int = 0,
    device: str | torch.device | None = "cpu",
    dataset_name: str | None = None,
    max_steps: int | None = None,
) -> CellResult:
    """The uniform random agent on ``task``: ``n_agents`` x ``n_episodes`` episodes, all at once."""
    n_agents, n_episodes, seed, max_steps = check_cell_args(n_agents, n_episodes, seed, max_steps, learners="n_agents")
    dev = _device(device)
    preflight_random(task, n_agents=n_agents, n_episodes=n_episodes, seed=seed)
    _, episode_seed = cell_seeds(seed)
    g_ep = torch.Generator(device=dev).manual_seed(episode_seed)
    start = time.perf_counter()

    def uniform(obs: torch.Tensor) -> torch.Tensor:
        return obs.new_zeros(*obs.shape[:2], task.n_actions)

    sample = task.impl.random_sample(task, dev)
    extra: dict[str, Any] = {"sample": sample} if sample is not None else {}
    s, cut = play_policies(uniform, task, n_agents, n_episodes, generator=g_ep, device=dev, max_steps=max_steps,
                           **extra)
    return CellResult(
        dataset_name or task.name, RANDOM_AGENT, n_agents, n_episodes, seed,
        s.cpu().double().numpy(), time.perf_counter() - start, str(dev), [], "uniform random actions",
        cut.cpu().numpy(), max_steps,
    )
