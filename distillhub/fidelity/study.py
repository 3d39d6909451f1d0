"""A fidelity study: does a dataset's one-step score rank architectures the way RL training does?

Sample ``n_archs`` architectures from a search space; score each by the dataset's one-step proxy and
by the baselines (parameter count, FLOPs, synflow, a random dataset of the same shape); train each by
PPO on the real environment for ``ppo_steps`` steps with ``seeds`` seeds (cached, see
:mod:`.groundtruth`); and report how well every proxy ranks the architectures against that ground
truth (:mod:`.metrics`), beside the ground truth's own noise ceiling.

``distillhub fidelity DATASET``, ``distillhub table eval/fidelity.yaml`` and :func:`distillhub.fidelity`
all call :func:`run_fidelity`.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from distillhub.dataset import Dataset
from distillhub.errors import InvalidSettingsError, InvalidSpecError
from distillhub.executors import Executor, get_executor
from distillhub.fidelity.groundtruth import GT_PROTOCOL, ground_truth, protocol_of
from distillhub.fidelity.metrics import METRICS, bootstrap_metrics, noise_ceiling, rank_metrics
from distillhub.fidelity.ppo import PPOConfig, check_trainable, effective_config
from distillhub.fidelity.proxies import one_step_scores, random_dataset, synflow
from distillhub.learners.space import SearchSpace, load_space

__all__ = ["PROXIES", "FidelityResult", "FidelitySettings", "run_fidelity"]

# proxy column of the architecture table -> its label in the metrics table
PROXIES = {
    "one_step": "one-step score",
    "random_data": "one-step, random dataset",
    "n_params": "parameter count",
    "flops": "FLOPs",
    "synflow": "synflow (zero-cost)",
    "noise_ceiling": "noise ceiling (split-half seeds)",
}
METRIC_LABELS = {
    "spearman": "Spearman rho", "kendall": "Kendall tau-b", "spearman_top5": "rho top-5", "spearman_top10": "rho top-10",
    "spearman_top20": "rho top-20", "top1_pct_of_best": "top-1 % of best", "regret_at_1_pct": "regret@1 %",
}


@dataclass
class FidelitySettings:
    """A fidelity study's settings (``distillhub fidelity --help`` lists them with these docstrings)."""

    space: str = ""
    """Search space: a built-in name (mlp, nature-cnn) or a YAML file (see distillhub/learners/space.py); empty:
    the built-in space of the dataset's learners (nature-cnn on Atari, mlp elsewhere)."""
    n_archs: int = 200
    """Distinct architectures sampled from the space."""
    space_seed: int = 0
    """Seed of the architecture sample (the same seed gives the same architectures, and more extend fewer)."""
    ppo_steps: int = 100_000
    """Ground truth: PPO budget of each policy in environment steps (rounded up to whole rollouts)."""
    seeds: int = 3
    """Ground truth: PPO seeds per architecture (seeds 0..n-1; two or more give a noise ceiling)."""
    gt_episodes: int = 20
    """Ground truth: episodes scoring each trained policy (actions sampled)."""
    learners: int = 20
    """One-step score: learners per architecture, each trained one step on the dataset."""
    episodes: int = 10
    """One-step score: episodes per learner."""
    seed: int = 0
    """Seed of the one-step cells, the random dataset, synflow and the bootstrap."""
    bootstrap: int = 1000
    """Bootstrap resamples of each 95 percent interval (0: none)."""
    jobs: int = 1
    """Worker processes training the PPO ground truth, one torch thread each (2 on a 2-core CPU)."""
    chunk: int = 48
    """Policies per batched PPO run (one environment, one backward pass); results are cached per run."""
    device: str = "cpu"
    """Where the ground truth's PPO networks and updates and the one-step cells run (cpu, cuda, cuda:N, auto);
    environments and generators stay on the CPU. A CUDA result is cached apart from the CPU one."""

    def __post_init__(self) -> None:
        positive = ("n_archs", "ppo_steps", "seeds", "gt_episodes", "learners", "episodes", "jobs", "chunk")
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                what = "budget of environment steps" if name == "ppo_steps" else "value"
                raise InvalidSettingsError(f"--{name.replace('_', '-')} must be a positive integer ({what}), got {v!r}")
        if self.n_archs < 3:
            raise InvalidSettingsError(f"--n-archs must be at least 3 to rank anything, got {self.n_archs}")
        if isinstance(self.bootstrap, bool) or not isinstance(self.bootstrap, int) or self.bootstrap < 0:
            raise InvalidSettingsError(f"--bootstrap must be an integer >= 0, got {self.bootstrap!r}")


@dataclass
class FidelityResult:
    """A study's outcome: ``metrics`` (one row per proxy and metric, with a 95% interval) and ``archs``
    (one row per architecture: its spec and fields, every proxy's score and the ground truth per seed)."""

    dataset: str
    task: str
    settings: FidelitySettings
    ppo: PPOConfig
    space: SearchSpace
    metrics: pd.DataFrame
    archs: pd.DataFrame
    seconds: dict[str, float] = field(default_factory=dict)
    protocol: str = GT_PROTOCOL
    """How the ground truth was trained: ``batched-ppo-v1`` (N-D cart-pole) or ``ppo-run-v1`` (one PPORun each)."""

    def table(self) -> pd.DataFrame:
        """Proxies x metrics, each cell ``value [low, high]``."""
        def cell(r) -> str:
            if not math.isfinite(r.value):
                return "—"
            digits = 1 if r.metric.endswith("_pct") else 2
            ci = f" [{r.ci_low:.{digits}f}, {r.ci_high:.{digits}f}]" if math.isfinite(r.ci_low) else ""
            return f"{r.value:.{digits}f}{ci}"

        m = self.metrics.assign(cell=[cell(r) for r in self.metrics.itertuples()])
        wide = m.pivot(index="proxy", columns="metric", values="cell")
        wide = wide.loc[[PROXIES[k] for k in PROXIES if PROXIES[k] in wide.index], list(METRICS)]
        wide.columns = [METRIC_LABELS[c] for c in wide.columns]
        wide.index.name, wide.columns.name = None, None
        return wide

    def groups(self, proxy: str = "one_step") -> pd.DataFrame:
        """Where ``proxy`` (a column of ``archs``: ``one_step``, ``n_params``, ...) mis-ranks, by architecture
        group (:func:`distillhub.fidelity.metrics.group_ranking`): per depth, width band, activation,
        init and output gain, the mean truth and proxy, the rank shift and the rho within the group."""
        from distillhub.fidelity.metrics import group_ranking

        return group_ranking(self.archs, proxy=proxy)

    def groups_markdown(self) -> str:
        """The one-step score's :meth:`groups` as a Markdown section (:func:`groups_markdown`)."""
        return groups_markdown(self.archs)

    def summary(self) -> str:
        """The title line: dataset, space, sizes and the one-step score's rho."""
        s, r = self.settings, self.metrics.set_index(["key", "metric"])
        rho = r.loc[("one_step", "spearman")]
        ceiling = r.loc[("noise_ceiling", "spearman")]
        ci = f" [{rho.ci_low:.2f}, {rho.ci_high:.2f}]" if math.isfinite(rho.ci_low) else ""
        return (f"{self.dataset}: one-step score vs PPO ({s.ppo_steps:,} steps x {s.seeds} seeds) on {s.n_archs} "
                f"architectures of `{self.space.name}`: Spearman rho = {rho.value:.2f}{ci}"
                + (f" (noise ceiling {ceiling.value:.2f})" if math.isfinite(ceiling.value) else ""))

    def notes(self) -> list[str]:
        s, p = self.settings, self.ppo
        return [
            (f"Ground truth: PPO on {self.task} ({self.protocol}: `distillhub rl`'s algorithm, {p.n_envs} envs x "
             f"{p.n_steps} steps a rollout, {p.policy_epochs} epochs, minibatch {p.minibatch}, lr {p.lr:g}), "
             f"{s.ppo_steps:,} environment steps per policy, seeds 0..{s.seeds - 1}, each policy scored over "
             f"{s.gt_episodes} episodes with sampled actions; an architecture's truth is the mean over its seeds."),
            (f"One-step score: {s.learners} learners x {s.episodes} episodes per architecture (seed {s.seed}), "
             "trained one SGD step on the dataset (`distillhub eval DATASET --dist SPEC`)."),
            ("Baselines on the same architectures: parameter count, FLOPs, synflow (data-free, float64, 3 inits), "
             "and the one-step score of a random dataset of the same shape and inner lr."),
            (f"Intervals: 95% percentile bootstrap over architectures ({s.bootstrap} resamples). Noise ceiling: the "
             "same metrics between the mean of one half of the seeds and the other half, averaged over splits."),
            ("regret@1 %: the share of the best true return lost by taking the proxy's favourite "
             "(100 - top-1 % of best)."),
        ]

    def figure(self):
        from distillhub.plots import fidelity_figure

        s = self.settings
        return fidelity_figure(self.archs, title=f"{self.dataset}: one-step score vs PPO return ({s.ppo_steps:,} steps x "
                                                 f"{s.seeds} seeds), space `{self.space.name}`")

    def write(self, out_dir: str | os.PathLike, name: str = "fidelity") -> list[Path]:
        """``NAME.md`` (notes and the table), ``NAME.csv`` and ``NAME.json`` (the metrics' rows; the JSON
        also the settings), ``NAME-archs.csv`` (every architecture's scores) and ``NAME.png`` (the scatter)."""
        from distillhub.plots import save_figure

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        md = (f"# {self.summary()}\n\n" + "".join(f"- {n}\n" for n in self.notes()) + "\n" + self.table().to_markdown()
              + "\n\n" + self.groups_markdown())
        paths = [out / f"{name}.md", out / f"{name}.csv", out / f"{name}.json", out / f"{name}-archs.csv"]
        paths[0].write_text(md)
        paths[1].write_text(self.metrics.to_csv(index=False))
        paths[2].write_text(json.dumps({"summary": self.summary(), "settings": self.settings_dict(),
                                        "metrics": json.loads(self.metrics.to_json(orient="records")),
                                        "seconds": self.seconds}, indent=2) + "\n")
        paths[3].write_text(self.archs.to_csv(index=False))
        paths.append(save_figure(self.figure(), out / f"{name}.png"))
        return paths

    def settings_dict(self) -> dict[str, Any]:
        return {"dataset": self.dataset, "task": self.task, **asdict(self.settings), "space_definition": self.space.to_dict(),
                "ppo": self.ppo.to_dict(), "protocol": self.protocol}


def groups_markdown(archs: pd.DataFrame) -> str:
    """Where the one-step score of a study's ``archs`` (its ``-archs.csv``) mis-ranks, as a Markdown section:
    :func:`distillhub.fidelity.metrics.group_ranking`'s rows, the largest rank shifts first."""
    from distillhub.fidelity.metrics import group_ranking

    g = group_ranking(archs).sort_values("rank_shift", ascending=False, key=lambda c: c.abs())
    g = g.assign(group=[f"{f} = {v}" for f, v in zip(g.field, g.value, strict=True)])
    table = g[["group", "n", "truth_mean", "proxy_mean", "rank_shift", "spearman_within"]].rename(columns={
        "truth_mean": "mean RL return", "proxy_mean": "mean one-step score",
        "rank_shift": "rank shift (one-step - RL percentile)", "spearman_within": "rho within"})
    return ("## Where the one-step score mis-ranks, by architecture group\n\n"
            "Rank shift: the group's mean percentile rank by the one-step score minus its rank by RL "
            "(+0.30: the one-step score puts it 30 points above where RL puts it, over-rated; negative: "
            "under-rated). Largest shifts first.\n\n"
            + table.to_markdown(index=False, floatfmt=".2f") + "\n")


def _dataset(ref: Dataset | str | os.PathLike) -> Dataset:
    if isinstance(ref, Dataset):
        return ref
    from distillhub.registry import load_dataset

    return load_dataset(ref)


def run_fidelity(dataset: Dataset | str | os.PathLike, settings: FidelitySettings | None = None, *,
                 ppo: PPOConfig | None = None, progress: bool = False, executor: str | Executor | None = None,
                 **overrides: Any) -> FidelityResult:
    """Run a fidelity study of ``dataset`` (a :class:`Dataset`, name or folder); ``overrides`` replace
    fields of ``settings`` (e.g. ``n_archs=20, seeds=2``). Everything is seeded: the same settings give the
    same tables (the ground truth, cached or not, bit for bit). ``executor`` (``local``, ``ray``) runs the
    ground truth's chunks and the one-step cells; by default the ground truth runs in ``settings.jobs``
    local processes and the cells here."""
    settings = replace(settings or FidelitySettings(), **overrides)
    ppo = ppo or PPOConfig()
    if executor is not None:
        executor = get_executor(executor)  # one Ray connection for the ground truth and the cells
    from distillhub.limits import check_device

    check_device(settings.device)  # `cuda` without CUDA: one line, before anything runs
    space = load_space(settings.space) if settings.space else None  # a bad space fails before any dataset loads
    ds = _dataset(dataset)
    task = ds.task
    check_trainable(task)
    ppo = effective_config(task, ppo)  # MuJoCo/gym: the family's own PPO defaults where none was given
    arch = task.impl.learner_arch
    if space is None:
        space = load_space("nature-cnn" if arch == "nature_cnn" else "mlp")
        settings = replace(settings, space=space.name)
    if space.family != arch:
        raise InvalidSpecError(f"search space `{space.name}` holds {space.family} learners; {ds.name} is a "
                               f"{task.family} task whose learners are {arch}: use a {arch} space such as "
                               f"`{'nature-cnn' if arch == 'nature_cnn' else 'mlp'}`")
    specs = space.sample(settings.n_archs, settings.space_seed)
    seconds: dict[str, float] = {}

    t0 = time.perf_counter()
    gt = ground_truth(task, specs, seeds=settings.seeds, env_steps=settings.ppo_steps, config=ppo,
                      episodes=settings.gt_episodes, jobs=settings.jobs, chunk=settings.chunk, progress=progress,
                      executor=executor, device=settings.device)
    seconds["ground_truth"] = time.perf_counter() - t0
    per_seed = gt.pivot(index="spec", columns="seed", values="score").loc[[str(s) for s in specs]]

    t0 = time.perf_counter()
    one = one_step_scores(ds, specs, n_learners=settings.learners, n_episodes=settings.episodes, seed=settings.seed,
                          progress=progress, desc=f"one-step scores ({ds.name})", executor=executor,
                          device=settings.device)
    seconds["one_step"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    rnd = one_step_scores(random_dataset(ds, seed=settings.seed), specs, n_learners=settings.learners,
                          n_episodes=settings.episodes, seed=settings.seed, progress=progress,
                          desc="one-step scores (random dataset)", executor=executor, device=settings.device)
    seconds["random_data"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    syn = [synflow(s, task, seed=settings.seed) for s in specs]
    seconds["synflow"] = time.perf_counter() - t0

    archs = pd.DataFrame({
        # a CNN of the nature_cnn space has alpha_a's fixed shape: no depth or width to group by
        "spec": [str(s) for s in specs], "L": [s.L if s.family == "mlp" else np.nan for s in specs],
        "h": [s.h if s.L and s.family == "mlp" else np.nan for s in specs],
        "act": [s.act if s.L else "" for s in specs], "init": [s.init for s in specs],
        "out_gain": [s.output_gain for s in specs],
        "n_params": [s.n_params(task.obs_dim, task.n_actions) for s in specs],
        "flops": [s.flops(task.obs_dim, task.n_actions) for s in specs],
        "synflow": syn, "one_step": one, "random_data": rnd,
        "gt_mean": per_seed.mean(axis=1).to_numpy(), "gt_std": per_seed.std(axis=1, ddof=0).to_numpy(),
    })
    for seed in per_seed.columns:
        archs[f"gt_seed{seed}"] = per_seed[seed].to_numpy()

    truth = archs["gt_mean"].to_numpy()
    rows = []
    for key, label in PROXIES.items():
        if key == "noise_ceiling":
            fn = noise_ceiling(per_seed.to_numpy())
        else:
            fn = _paired(archs[key].to_numpy(dtype=np.float64), truth)
        stats = bootstrap_metrics(fn, len(archs), n_resamples=settings.bootstrap, seed=settings.seed)
        for i, metric in enumerate(METRICS):
            v, lo, hi = stats[metric]
            rows.append({"dataset": ds.name, "proxy": label, "key": key, "metric": metric, "value": v, "ci_low": lo,
                         "ci_high": hi, "n_archs": len(archs), "n_learners": settings.learners,
                         "n_episodes": settings.episodes, "seed": settings.seed,
                         "seconds": seconds.get("ground_truth" if key == "noise_ceiling" else key, 0.0) if i == 0 else 0.0})
    return FidelityResult(ds.name, task.name, settings, ppo, space, pd.DataFrame(rows), archs, seconds, protocol_of(task))


def _paired(proxy: np.ndarray, truth: np.ndarray):
    """The metrics of ``proxy`` against ``truth`` on the architectures ``index``."""
    return lambda index: rank_metrics(proxy[index], truth[index])


def settings_from_mapping(d: dict[str, Any], *, where: str) -> tuple[FidelitySettings, PPOConfig]:
    """A definition's ``fidelity:`` mapping (settings, plus an optional ``ppo:`` mapping)."""
    d = dict(d or {})
    ppo = d.pop("ppo", {}) or {}
    known, known_ppo = {f.name for f in fields(FidelitySettings)}, {f.name for f in fields(PPOConfig)}
    bad = sorted(set(d) - known) + sorted(f"ppo.{k}" for k in set(ppo) - known_ppo)
    if bad:
        raise InvalidSettingsError(f"{where}: unknown fidelity setting(s) {', '.join(bad)}; known: "
                                   f"{', '.join(sorted(known))}, ppo: {{{', '.join(sorted(known_ppo))}}}")
    return FidelitySettings(**d), PPOConfig(**ppo)
