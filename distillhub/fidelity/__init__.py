"""Fidelity: does a dataset's one-step score rank architectures the way RL training does?

- :mod:`.ppo`: many PPO policies of different shapes trained at once in one batched cart-pole, each
  bit for bit what it is trained alone;
- :mod:`.groundtruth`: every architecture x seed trained and scored, cached on disk per task;
- :mod:`.proxies`: the one-step score and the baselines (parameters, FLOPs, synflow, a random dataset);
- :mod:`.metrics`: rank correlations, top-k, regret@1 and the noise ceiling, with bootstrap intervals;
- :mod:`.study`: the study itself, :func:`run_fidelity` (``distillhub fidelity``, ``dh.fidelity``).
"""

from distillhub.fidelity.batched_ppo import BatchedPPO, train_policies
from distillhub.fidelity.groundtruth import ground_truth
from distillhub.fidelity.metrics import rank_metrics
from distillhub.fidelity.ppo import PPOConfig
from distillhub.fidelity.proxies import one_step_scores, random_dataset, synflow
from distillhub.fidelity.study import FidelityResult, FidelitySettings, run_fidelity

__all__ = ["BatchedPPO", "FidelityResult", "FidelitySettings", "PPOConfig", "ground_truth", "one_step_scores",
           "random_dataset", "rank_metrics", "run_fidelity", "synflow", "train_policies"]
