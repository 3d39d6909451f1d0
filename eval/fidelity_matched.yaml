# Issue 32: the same study in a parameter-matched space, so that size cannot explain the ranking: the first 100
# distinct architectures of the `mlp` space's seed stream with 5,000 +- 15% parameters on 2-D cart-pole (alpha_c,
# L=2 h=64, has 4,996), varying depth (1-4 hidden layers at the matching width), activation, init and output gain.
# About 4% of the space's draws fall in the band (2,380 draws for 100). Four PPO seeds: with three, the learning-curve
# area's noise ceiling (one seed against two) was 0.78, with four (two against two) 0.85; the final return is seed
# noise here (ceiling 0.09-0.14). Measured cost on this 2-core machine: about 17 s a policy on one thread, so 400
# policies x 400k steps take about 1 h with `jobs: 2` on a free machine (2 h beside other work), plus about 5 minutes
# of proxy cells. Resumes from the cache, and shares nothing with fidelity_gt.yaml except the architectures both draw.
kind: fidelity
title: "Parameter-matched fidelity: cartpole-2d-k3, 100 architectures of `mlp` with 5,000 +- 15% parameters, PPO 400k steps x 4 seeds"
datasets:
  - {source: cartpole-2d-k3}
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
  - "The space: the `mlp` space (0-4 hidden layers, width 8-512 log-uniform, five activations, four inits, three output gains) cut to the architectures with 4,250 to 5,750 parameters on cartpole-2d (8 inputs, 4 actions); 0-layer nets (36 parameters) cannot be in it."
