# Issue 32: a ground truth worth ranking, on 2-D cart-pole. The first 60 architectures of the built-in `mlp` space (the
# same seed stream as fidelity.yaml's 200: a later run with more reads these from the cache), each
# trained by PPO for 400,000 environment steps (where PPO has learned: at the 100,000 of fidelity.yaml the best
# architecture's mean return is 246 of 500) with 3 seeds, against cartpole-2d-k3's one-step score, the proxies
# meant to survive scale (inner lr calibrated over 1/16..16, 5 SGD steps, 2,000-step episodes, two free
# combinations) and the baselines, for both targets (return at the budget, learning-curve area).
# Expected cost on this 2-core machine, measured at a tiny size (24 policies x 4,000 steps, batched, one thread,
# with other training runs on the machine): 0.125 s per policy per 1k PPO steps, so 600 policies x 400k steps =
# 30,000 core-seconds, about 4 hours with `jobs: 2` on a busy machine (about 2 hours on a free one: the 100k
# study took 30 minutes), plus about 10 minutes of proxy cells (each proxy is 200 one-step cells; the
# calibration 4 more, the longer episodes up to 4x as long). Resumes from DISTILLHUB_CACHE/groundtruth.
kind: fidelity
title: "Ground truth worth ranking: cartpole-2d-k3, 60 architectures of `mlp`, PPO 400k steps x 3 seeds"
datasets:
  - {source: cartpole-2d-k3}
fidelity:
  space: mlp
  n_archs: 60
  space_seed: 0
  ppo_steps: 400000
  seeds: 3
  gt_episodes: 20
  learners: 20
  episodes: 10
  seed: 0
  bootstrap: 1000
  jobs: 2
  lr_grid: [0.0625, 0.25, 1, 4, 16]
  small_step: 0.015625
  k_steps: 5
  horizon: 2000
  bins: 4
  noise_ceiling: required
  min_ceiling: 0.8
  ppo: {n_envs: 10, n_steps: 200, policy_epochs: 4, minibatch: 512, lr: 0.00025}
notes:
  - "The space: 0-4 hidden layers, width 8-512 (log-uniform integers), activation tanh/relu/elu/leaky_relu/identity, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1 (`distillhub/learners/space.py`)."
