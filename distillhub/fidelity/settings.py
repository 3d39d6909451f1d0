"""A fidelity study's settings: what it samples, trains and scores (:class:`FidelitySettings`), the proxies and
targets it reports, and the settings read from a definition's ``fidelity:`` mapping."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from distillhub.errors import InvalidSettingsError
from distillhub.fidelity.budget import ParamBudget
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.proxies import (
    LR_GRID,
    MAX_K_STEPS,
    parse_lr_grid,
)

__all__ = ["METRIC_LABELS", "PROXIES", "TARGETS", "FidelitySettings", "settings_from_mapping"]

PROXIES = {
    "one_step": "one-step score",
    "lr_calibrated": "one-step, inner lr calibrated",
    "small_step": "one-step, small inner lr",
    "k_step": "k-step score",
    "long_horizon": "one-step, longer episodes",
    "combo_rank": "combination: mean rank of one-step and params",
    "combo_binned": "combination: size bin, then one-step",
    "combo_zero": "combination: mean rank of small-step and synflow",
    "random_data": "one-step, random dataset",
    "n_params": "parameter count",
    "flops": "FLOPs",
    "synflow": "synflow (zero-cost)",
    "noise_ceiling": "noise ceiling (split-half seeds)",
}
TARGETS = {"return": "return at budget", "auc": "learning-curve area"}
"""The ground truth's two targets: an architecture's mean return after PPO (over its seeds), and the mean over
rollouts of its PPO training return (:func:`~distillhub.fidelity.groundtruth.curve_area`), how fast it learns."""
METRIC_LABELS = {
    "spearman": "Spearman rho", "kendall": "Kendall tau-b", "partial_spearman": "partial rho | params",
    "spearman_binned": "rho in size bins", "spearman_top5": "rho top-5", "spearman_top10": "rho top-10",
    "spearman_top20": "rho top-20", "top1_pct_of_best": "top-1 % of best", "regret_at_1_pct": "regret@1 %",
}
NOT_PROXIES = ("noise_ceiling",)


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
    param_budget: ParamBudget | None = None
    """Parameter-matched space: keep only the architectures whose parameter count on the task is within
    +-TOL of N (N[:TOL], e.g. 5000:0.15; in a definition {target: N, tolerance: 0.15}), drawn from the space's
    own seed stream until n-archs are found (a bounded number of draws); none: the whole space."""
    lr_grid: tuple[float, ...] = LR_GRID
    """Inner-lr calibration proxy: multipliers of the dataset's inner lr (1/16,1/4,1,4,16), each architecture
    scored at each and its best kept; costs one one-step evaluation per multiplier besides 1 (off: none)."""
    small_step: float = 0.0
    """Small-step proxy: the one-step score with the dataset's inner lr times this multiplier (e.g. 0.015625,
    1/64): the direction of the first step without its size, which ranks learning speed better on the matched
    cart-pole study (docs/experiments.md); one more one-step evaluation (0: none)."""
    k_steps: int = 5
    """k-step proxy: SGD steps (2-10) on the dataset with its inner lr before scoring; one more one-step
    evaluation (0: none)."""
    horizon: int = 2000
    """Longer-episodes proxy: the one-step score with episodes capped at this many steps instead of the
    environment's limit (cart-pole's 500, where good learners tie); up to horizon/500 times a one-step evaluation;
    only on tasks with a return cap (0: none)."""
    bins: int = 4
    """Parameter-count bins (quantiles of log params) for rho within bins and the binned combination."""
    noise_ceiling: str = "auto"
    """auto: a noise ceiling when there are two or more seeds; required: refuse a ground truth of one seed."""
    min_ceiling: float = 0.8
    """A ground truth whose noise ceiling (Spearman, return at budget) is below this is called too noisy to
    rank: the summary says so and headlines no rho."""

    def __post_init__(self) -> None:
        from distillhub.distill.settings import Rule, check_fields, cpu_cores

        steps = Rule(int, low=1, note="a budget of environment steps")
        check_fields(self, {
            "space": Rule(str), "n_archs": Rule(int, low=3, note="three or more to rank anything"),
            "space_seed": Rule(int, low=0, high=2**64 - 1), "ppo_steps": steps, "seeds": Rule(int, low=1),
            "gt_episodes": Rule(int, low=1), "learners": Rule(int, low=1), "episodes": Rule(int, low=1),
            "seed": Rule(int, low=0, high=2**64 - 1), "bootstrap": Rule(int, low=0, note="0: none"),
            "jobs": Rule(int, low=1, high=cpu_cores, note="this machine's cores"), "chunk": Rule(int, low=1),
            "device": Rule(str, required=True),
            "k_steps": Rule(int, low=0, high=MAX_K_STEPS, note="0: none; 2 to 10 steps"),
            "horizon": Rule(int, low=0, note="0: none"), "bins": Rule(int, low=1, high=100),
            "small_step": Rule(float, low=0, high=1, note="a multiplier of the inner lr below 1; 0: none"),
            "noise_ceiling": Rule(str, choices=("auto", "required")), "min_ceiling": Rule(float, low=0, high=1),
        })
        if self.k_steps == 1:
            raise InvalidSettingsError("--k-steps 1 is the one-step score itself; give 2 to 10 steps, or 0 for none")
        self.param_budget = ParamBudget.parse(self.param_budget)
        self.lr_grid = parse_lr_grid(self.lr_grid)
        if self.noise_ceiling == "required" and self.seeds < 2:
            raise InvalidSettingsError(f"a noise ceiling needs two or more PPO seeds, got --seeds {self.seeds}: "
                                       "give --seeds 2 or more (3 splits its seeds three ways), or --noise-ceiling auto")


def settings_from_mapping(d: dict[str, Any], *, where: str) -> tuple[FidelitySettings, PPOConfig]:
    """A definition's ``fidelity:`` mapping (settings, plus an optional ``ppo:`` mapping)."""
    if not isinstance(d or {}, dict):
        raise InvalidSettingsError(f"{where}: `fidelity` must be a mapping of settings, got {type(d).__name__}")
    d = dict(d or {})
    ppo = d.pop("ppo", {}) or {}
    if not isinstance(ppo, dict):
        raise InvalidSettingsError(f"{where}: `fidelity.ppo` must be a mapping of PPO settings, got {type(ppo).__name__}")
    if any(not isinstance(key, str) for key in [*d, *ppo]):
        raise InvalidSettingsError(f"{where}: fidelity setting names must be strings")
    known, known_ppo = {f.name for f in fields(FidelitySettings)}, {f.name for f in fields(PPOConfig)}
    bad = sorted(set(d) - known) + sorted(f"ppo.{k}" for k in set(ppo) - known_ppo)
    if bad:
        raise InvalidSettingsError(f"{where}: unknown fidelity setting(s) {', '.join(bad)}; known: "
                                   f"{', '.join(sorted(known))}, ppo: {{{', '.join(sorted(known_ppo))}}}")
    return FidelitySettings(**d), PPOConfig(**ppo)
