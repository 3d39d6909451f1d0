"""Fidelity: does a dataset's one-step score rank architectures the way RL training does?

- :mod:`.ppo`: many PPO policies of different shapes trained at once in one batched cart-pole, each
  bit for bit what it is trained alone;
- :mod:`.groundtruth`: every architecture x seed trained and scored, cached on disk per task, with its
  learning curve (the second target, its area);
- :mod:`.budget`: a parameter-matched space (only the architectures near a parameter count);
- :mod:`.proxies`: the one-step score, the proxies meant to survive scale (inner-lr calibration, k steps,
  longer episodes, free combinations; :func:`evaluate_calibrated` is ``distillhub eval --calibrate-lr``) and
  the baselines (parameters, FLOPs, synflow, a random dataset);
- :mod:`.metrics`: rank correlations (also with the parameter count held fixed, and within size bins), top-k,
  regret@1 and the noise ceiling, with bootstrap intervals;
- :mod:`.study`: the study itself, :func:`run_fidelity` (``distillhub fidelity``, ``dh.fidelity``), and the
  dataset card's ``fidelity`` block built from it (:func:`fidelity_card_block`).
"""

from distillhub.fidelity.batched_ppo import BatchedPPO, train_policies
from distillhub.fidelity.budget import ParamBudget, sample_within
from distillhub.fidelity.groundtruth import ground_truth
from distillhub.fidelity.metrics import partial_spearman, rank_metrics
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.proxies import (
    LR_GRID,
    calibrated_scores,
    evaluate_calibrated,
    k_step_scores,
    one_step_scores,
    random_dataset,
    synflow,
)
from distillhub.fidelity.study import (
    FidelityResult,
    FidelitySettings,
    fidelity_card_block,
    format_card_block,
    run_fidelity,
)

__all__ = ["LR_GRID", "BatchedPPO", "FidelityResult", "FidelitySettings", "PPOConfig", "ParamBudget", "calibrated_scores",
           "evaluate_calibrated", "fidelity_card_block", "format_card_block", "ground_truth", "k_step_scores",
           "one_step_scores", "partial_spearman", "random_dataset", "rank_metrics", "run_fidelity", "sample_within",
           "synflow", "train_policies"]
