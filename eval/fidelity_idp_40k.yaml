# Issue 12: the InvertedDoublePendulum study again at twice its PPO budget (40,000 environment steps per
# policy, 10 architectures x 2 seeds, the first 10 of the same space sample), to see whether a longer
# ground truth separates the architectures. About 25 minutes on one free core (jobs: 1).
kind: fidelity
title: "Fidelity of inverteddoublependulum-k64's one-step score: 10 architectures, PPO ground truth (40k steps x 2 seeds)"
datasets:
  - {source: inverteddoublependulum-k64}
fidelity:
  space: mlp
  n_archs: 10
  space_seed: 0
  ppo_steps: 40000
  seeds: 2
  gt_episodes: 10
  learners: 10
  episodes: 5
  seed: 0
  bootstrap: 1000
  jobs: 1
notes:
  - "A small study: 10 architectures (the first 10 of the 12 in fidelity_idp) and 40,000 PPO steps per policy; the intervals are wide accordingly."
  - "The space: 0-4 hidden layers, width 8-512 (log-uniform integers), activation tanh/relu/elu/leaky_relu/identity, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1 (`distillhub/learners/space.py`)."
