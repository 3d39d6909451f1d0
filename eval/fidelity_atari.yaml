# Issue 12: an Atari fidelity study at the size that fits a session of this 2-core CPU (no GPU). 6
# architectures of the `nature-cnn` space (alpha_a's shape; activation, init, gains vary), each trained by
# `distillhub rl atari`'s PPO on Centipede (one run per policy, Atari's own PPO settings) for 5,120
# environment steps with 2 seeds, against the one-step score of the authors' rl2sl/centipede-k10. About
# 30 minutes on one core; the truth at this budget is little more than each initialised network's play.
kind: fidelity
title: "Fidelity of rl2sl/centipede-k10's one-step score: 6 CNN architectures, PPO ground truth (5k steps x 2 seeds)"
datasets:
  - {source: rl2sl/centipede-k10}
fidelity:
  space: nature-cnn
  n_archs: 6
  space_seed: 0
  ppo_steps: 5120
  seeds: 2
  gt_episodes: 4
  learners: 4
  episodes: 1
  seed: 0
  bootstrap: 1000
  jobs: 1
notes:
  - "A smoke-size study: 6 architectures and 5,120 PPO steps (5 rollouts of 8 environments x 128 steps) per policy; Atari PPO needs millions of steps to learn, so this truth ranks how each initialised network plays after a few updates, and the intervals are wide."
  - "The space `nature-cnn`: alpha_a's fixed shape (so parameter count and FLOPs are one value for every architecture and rank nothing), activation relu/tanh/elu/leaky_relu, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1."
  - "Ground-truth episodes stop at 2,000 agent steps (Atari's `distillhub rl` evaluation cap); one-step scores play whole episodes (up to 27,000 steps)."
