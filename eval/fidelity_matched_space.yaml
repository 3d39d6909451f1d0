# Issue 32, part 3 (distil for ranking): the parameter-matched study of eval/fidelity_matched.yaml (same 100
# architectures, same cached PPO ground truth, 400k steps x 4 seeds) for a dataset distilled for the whole `mlp`
# space: PPMO on 2-D cart-pole with `--distribution space:mlp` (every learner a fresh draw of the space), started
# from the bundled cartpole-2d-k3 (`--init-from`), 2,400 s of training on one thread; its run folder is
# eval/distillation/cartpole-2d-k3-space/. This is the dataset its periodic evaluation selected (by the mean one-step
# score over fresh draws of the space: best at meta-epoch 300 of 1,931, so close to its start);
# fidelity_matched_space_last.yaml studies the last one (meta-epoch 1,931). The proxies are the matched study's: the one-step score at the dataset's
# own inner lr and at 1/64 of it (the small-step proxy), the calibrated grid, 5 steps, longer episodes. Only the
# proxy cells run (about 5 minutes); the ground truth is read from the cache that fidelity_matched.yaml fills.
kind: fidelity
title: "Parameter-matched fidelity of cartpole-2d-k3 distilled for the `mlp` space: 100 architectures with 5,000 +- 15% parameters, PPO 400k steps x 4 seeds"
datasets:
  - {source: ./distillation/cartpole-2d-k3-space/dataset, label: cartpole-2d-k3-space}
fidelity:
  space: mlp
  n_archs: 100
  space_seed: 0
  param_budget: {target: 5000, tolerance: 0.15}
  ppo_steps: 400000
  seeds: 4
  gt_episodes: 20
  learners: 20
  episodes: 10
  seed: 0
  bootstrap: 1000
  jobs: 1
  lr_grid: [0.0625, 0.25, 1, 4, 16]
  small_step: 0.015625
  k_steps: 5
  horizon: 2000
  bins: 4
  noise_ceiling: required
  min_ceiling: 0.8
  ppo: {n_envs: 10, n_steps: 200, policy_epochs: 4, minibatch: 512, lr: 0.00025}
notes:
  - "The space: the `mlp` space (0-4 hidden layers, width 8-512 log-uniform, five activations, four inits, three output gains) cut to the architectures with 4,250 to 5,750 parameters on cartpole-2d (8 inputs, 4 actions); 0-layer nets (36 parameters) cannot be in it."
