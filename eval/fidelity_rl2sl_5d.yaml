# Issue 12: the same study as eval/fidelity_5d.yaml (same 200 architectures, same cached ground truth), for the authors' 5-D k=6 file.
# The ground truth is shared with eval/fidelity_5d.yaml (DISTILLHUB_CACHE/groundtruth/cartpole-5d/): run that one
# first, or this one trains it (about 30 minutes on a free 2-core CPU with `jobs: 2`).
kind: fidelity
mirror: ../../shared/reference/rl-to-sl-2025
title: "Fidelity of the authors' 5-D cart-pole k=6 (rl2sl/cartpole-5d-k6): 200 architectures, PPO ground truth (100k steps x 3 seeds)"
datasets:
  - {source: rl2sl/cartpole-5d-k6}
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
