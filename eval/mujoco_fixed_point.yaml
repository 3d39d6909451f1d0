# The authors' eight MuJoCo datasets under two estimates of the observation statistics they lack,
# beside the paper's Table 4. `warmup`: the trained learners play one episode each
# (capped at 1000 steps) through a running normaliser from mean 0 / variance 1, which is then frozen.
# `fixed-point`: from those statistics, the same learners play 1000 steps each under the frozen
# statistics and the states they visit are pooled into them, until the statistics move less than 1%
# (at most 8 iterations); see distillhub/evaluate/obsnorm.py. Both score the same learners on the
# same episode seeds. Adding an environment or a method is one entry per row / one column.
kind: comparison
title: "The authors' MuJoCo datasets (k=64, -v4, lambda learners): warm-up vs fixed-point observation statistics, beside the paper (mean ± std across learners)"
mirror: ../../shared/reference/rl-to-sl-2025
columns: [Random (paper), Full distillation (paper), warm-up, fixed-point]
within:
  - {column: warm-up, paper: Full distillation (paper), sigmas: 2, label: "warm-up within paper ± 2 std"}
  - {column: fixed-point, paper: Full distillation (paper), sigmas: 2, label: "fixed-point within paper ± 2 std"}
n_learners: 20
n_episodes: 5
seed: 0
notes:
  - "Paper columns: Table 4 of the paper (MuJoCo -v4, k = 64; mean ± std over 5 distillations or 5 RL agents; the paper does not say how many episodes per cell), quoted from the paper and rounded to one decimal here (exact in the CSV/JSON)."
  - "warm-up / fixed-point: this project's evaluation of the authors' files, 20 learners x 5 episodes per cell, actions sampled; std is across learners (the paper's std is across distillations). Each row's note (CSV/JSON) gives the fixed-point iterations run, the final relative change and the residual."
  - "'within paper ± 2 std': |ours - paper mean| <= 2 x the paper's std of its full distillation column; the last row counts the environments within."
  - "The authors' MuJoCo script (upstream src/mujoco_distillation, read, not run) pins gymnasium 1.1.1, whose VectorWrapper.step never calls the step_wait their VecNormalize overrides, so only reset observations went through their normaliser; and it recreates the environments (and the normaliser) with probability 1/10 every meta-epoch. Which statistics produced the published files is therefore uncertain."
rows:
  - label: Ant-v4
    cells:
      Random (paper): {paper: {mean: -52, std: 88}}
      Full distillation (paper): {paper: {mean: 3115, std: 319}}
      warm-up: {dataset: rl2sl/ant-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/ant-k64, obs_norm: fixed-point}
  - label: HalfCheetah-v4
    cells:
      Random (paper): {paper: {mean: -282, std: 79}}
      Full distillation (paper): {paper: {mean: 2226, std: 242}}
      warm-up: {dataset: rl2sl/halfcheetah-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/halfcheetah-k64, obs_norm: fixed-point}
  - label: Hopper-v4
    cells:
      Random (paper): {paper: {mean: 21, std: 23}}
      Full distillation (paper): {paper: {mean: 2168, std: 302}}
      warm-up: {dataset: rl2sl/hopper-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/hopper-k64, obs_norm: fixed-point}
  - label: Humanoid-v4
    cells:
      Random (paper): {paper: {mean: 123, std: 37}}
      Full distillation (paper): {paper: {mean: 544, std: 32}}
      warm-up: {dataset: rl2sl/humanoid-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/humanoid-k64, obs_norm: fixed-point}
  - label: HumanoidStandup-v4
    cells:
      Random (paper): {paper: {mean: 34034, std: 3028}}
      Full distillation (paper): {paper: {mean: 138478, std: 6037}}
      warm-up: {dataset: rl2sl/humanoidstandup-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/humanoidstandup-k64, obs_norm: fixed-point}
  - label: InvertedDoublePendulum-v4
    cells:
      Random (paper): {paper: {mean: 57, std: 16}}
      Full distillation (paper): {paper: {mean: 1235, std: 427}}
      warm-up: {dataset: rl2sl/inverteddoublependulum-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/inverteddoublependulum-k64, obs_norm: fixed-point}
  - label: Reacher-v4
    cells:
      Random (paper): {paper: {mean: -42.95, std: 4.05}}
      Full distillation (paper): {paper: {mean: -7.78, std: 0.57}}
      warm-up: {dataset: rl2sl/reacher-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/reacher-k64, obs_norm: fixed-point}
  - label: Walker2d-v4
    cells:
      Random (paper): {paper: {mean: 2.1, std: 5.1}}
      Full distillation (paper): {paper: {mean: 331.7, std: 117}}
      warm-up: {dataset: rl2sl/walker2d-k64, obs_norm: warmup}
      fixed-point: {dataset: rl2sl/walker2d-k64, obs_norm: fixed-point}
