# Issue 32: a parameter-matched study on MuJoCo. 30 architectures of the `mlp` space with 5,000 +- 15% parameters
# on InvertedDoublePendulum-v4 (11 inputs, 1 action; alpha_c has 4,993), each trained by `distillhub rl mujoco`'s
# PPO (one run per policy; MuJoCo's own clip 0.1 and no entropy bonus) for 300,000 environment steps with 3 seeds,
# against the bundled inverteddoublependulum-k64's one-step score and the proxies (the longer-episodes proxy is
# skipped: MuJoCo has no return cap). At 20,000-40,000 steps (fidelity_idp*.yaml) PPO had hardly started.
# Expected cost on this 2-core machine, measured at a tiny size (3 policies x 4,000 steps, one thread, with other
# training runs on the machine): 0.82 s per policy per 1k PPO steps, so 90 policies x 300k steps = 22,000
# core-seconds, about 3 hours with `jobs: 2` (less on a free machine), plus about 20 minutes of one-step cells
# (MuJoCo episodes of up to 1,000 steps). Each policy is cached as it ends: an interrupted run resumes.
kind: fidelity
title: "Parameter-matched fidelity on MuJoCo: inverteddoublependulum-k64, 30 architectures with 5,000 +- 15% parameters, PPO 300k steps x 3 seeds"
datasets:
  - {source: inverteddoublependulum-k64}
fidelity:
  space: mlp
  n_archs: 30
  space_seed: 0
  param_budget: {target: 5000, tolerance: 0.15}
  ppo_steps: 300000
  seeds: 3
  gt_episodes: 10
  learners: 10
  episodes: 5
  seed: 0
  bootstrap: 1000
  jobs: 2
  lr_grid: [0.0625, 0.25, 1, 4, 16]
  k_steps: 5
  bins: 4
  noise_ceiling: required
  min_ceiling: 0.8
notes:
  - "The space: the `mlp` space cut to the architectures with 4,250 to 5,750 parameters on InvertedDoublePendulum-v4 (11 observations, 1 action; the policy's log-std is not counted)."
