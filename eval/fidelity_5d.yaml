# Issue 12: does a one-step score rank architectures the way RL training does?
# 200 architectures of the built-in `mlp` search space, each trained by PPO on 5-D cart-pole for 100,000
# environment steps with 3 seeds (the ground truth, cached in DISTILLHUB_CACHE/groundtruth/cartpole-5d/ and
# shared by every 5-D cart-pole dataset), against the one-step score of the bundled cartpole-5d-k6 and the
# baselines. 63 minutes on this 2-core CPU with `jobs: 2` beside a distillation run; a second run reads the cache.
kind: fidelity
title: "Fidelity of cartpole-5d-k6's one-step score: 200 architectures, PPO ground truth (100k steps x 3 seeds)"
datasets:
  - {source: cartpole-5d-k6}
fidelity:
  space: mlp
  n_archs: 200
  space_seed: 0
  ppo_steps: 100000
  seeds: 3
  gt_episodes: 20
  learners: 20
  episodes: 10
  seed: 0
  bootstrap: 1000
  jobs: 2
  ppo: {n_envs: 10, n_steps: 200, policy_epochs: 4, minibatch: 512, lr: 0.00025}
notes:
  - "The space: 0-4 hidden layers, width 8-512 (log-uniform integers), activation tanh/relu/elu/leaky_relu/identity, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1 (`distillhub/learners/space.py`)."
  - "At 100,000 steps PPO has only begun to learn 5-D cart-pole: the architectures' mean returns run from 18 (about the random agent's level) to 89 of 500 (median 27), against 490 for the bundled dataset's own `lambda` learners after one step; the ground truth ranks the architectures by how fast PPO starts, which parameter count predicts (rho 0.88)."
