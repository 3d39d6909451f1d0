# Issue 12: a MuJoCo fidelity study at the size this 2-core CPU allows. 16 architectures of the `mlp` space,
# each trained by `distillhub rl mujoco`'s PPO on InvertedDoublePendulum-v4 (one run per policy: MuJoCo has no
# batched trainer; MuJoCo's own PPO settings) for 30,000 environment steps with 2 seeds, against the one-step
# score of the bundled inverteddoublependulum-k64. Prepared, not yet run: about 25 minutes on one core (estimated
# from 10,000-step Reacher-v4 policies at 13-16 s each on this CPU).
kind: fidelity
title: "Fidelity of inverteddoublependulum-k64's one-step score: 16 architectures, PPO ground truth (30k steps x 2 seeds)"
datasets:
  - {source: inverteddoublependulum-k64}
fidelity:
  space: mlp
  n_archs: 16
  space_seed: 0
  ppo_steps: 30000
  seeds: 2
  gt_episodes: 10
  learners: 10
  episodes: 5
  seed: 0
  bootstrap: 1000
  jobs: 1
notes:
  - "A small study: 16 architectures and 30,000 PPO steps per policy fit this CPU (the cart-pole studies have 200 at 100,000); the intervals are wide accordingly."
  - "The space: 0-4 hidden layers, width 8-512 (log-uniform integers), activation tanh/relu/elu/leaky_relu/identity, init orthogonal/xavier/kaiming/torch default, output gain 0.01/0.1/1 (`distillhub/learners/space.py`)."
