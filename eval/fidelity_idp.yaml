# Issue 12: a MuJoCo fidelity study at the size that fitted the end of a session on this 2-core CPU. 12
# architectures of the `mlp` space, each trained by `distillhub rl mujoco`'s PPO on InvertedDoublePendulum-v4
# (one run per policy: MuJoCo has no batched trainer; MuJoCo's own PPO settings) for 20,000 environment steps
# with 2 seeds, against the one-step score of the bundled inverteddoublependulum-k64. A few minutes with
# `jobs: 2`; raise n_archs, ppo_steps and seeds for a study that can separate architectures.
kind: fidelity
title: "Fidelity of inverteddoublependulum-k64's one-step score: 12 architectures, PPO ground truth (20k steps x 2 seeds)"
datasets:
  - {source: inverteddoublependulum-k64}
fidelity:
  space: mlp
  n_archs: 12
  space_seed: 0
  ppo_steps: 20000
  seeds: 2
  gt_episodes: 10
  learners: 10
  episodes: 5
  seed: 0
  bootstrap: 1000
  jobs: 2
notes:
  - "A small study: 12 architectures and 20,000 PPO steps per policy (the cart-pole studies have 200 at 100,000); the intervals are wide accordingly."
  - "The space: 0-4 hidden layers, width 8-512 (log-uniform integers), activation tanh/relu/elu/leaky_relu/identity, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1 (`distillhub/learners/space.py`)."
  - "At 20,000 steps PPO has hardly started on InvertedDoublePendulum: the architectures' mean returns are 46-88 (the random agent 57), so the truth is mostly noise and size (noise ceiling 0.75), while the dataset's one-step score ranges from 57 to 1,367, highest for the 0-layer nets."
