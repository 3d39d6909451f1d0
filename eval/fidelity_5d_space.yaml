# Issue 12, item 5: the fidelity study of eval/fidelity_5d.yaml (same 200 architectures, same cached ground
# truth) for cartpole-5d-k6 fine-tuned for the search space itself: PPMO with `--distribution space:mlp`,
# started from the bundled `lambda` dataset (`--init-from`), in eval/distillation/cartpole-5d-k6-space/.
kind: fidelity
title: "Fidelity of cartpole-5d-k6 fine-tuned for the `mlp` space: 200 architectures, PPO ground truth (100k steps x 3 seeds)"
datasets:
  - {source: ./distillation/cartpole-5d-k6-space/dataset, label: cartpole-5d-k6-space}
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
