# Table 4 of the paper: MuJoCo environments x {Random, RL, Full distillation}, the paper's numbers
# beside this project's. Random: the uniform random agent. RL: distillhub's PPO
# baseline (`distillhub rl mujoco`), where a run exists on this CPU (its run summary is read, not
# re-run). Full distillation: distillhub's own PPMO datasets (frozen observation statistics shipped in
# the artifact) and the authors' published k=64 datasets (no statistics shipped: estimated two ways,
# a warm-up and the learners' fixed point, one column each; see the notes and eval/mujoco_fixed_point.yaml).
# `distillhub table eval/table4.yaml --reuse` evaluates only cells that are not in eval/results/table4.json.
# A new result of ours is one entry in its row's cells, e.g. for a Hopper dataset and PPO run:
#   Full distillation (distillhub): {dataset: distillhub/hopper-k64}
#   RL (PPO): {run: distillation/ppo-hopper-v4}
kind: comparison
title: "Table 4: MuJoCo -v4, mean ± std (Random, RL = PPO, Full distillation = PPMO datasets, lambda learners): the paper's numbers beside this project's"
mirror: ../../shared/reference/rl-to-sl-2025
columns: [Random, Random (paper), RL (PPO), RL (PPO) (paper), Full distillation (distillhub), Full distillation (authors'), "Full distillation (authors', fixed point)", Full distillation (paper)]
within:
  - {column: Random, paper: Random (paper), label: "Random within paper ± 2 std"}
  - {column: RL (PPO), paper: RL (PPO) (paper), label: "PPO within paper ± 2 std"}
  - {column: Full distillation (distillhub), paper: Full distillation (paper), label: "distillhub within paper ± 2 std"}
  - {column: Full distillation (authors'), paper: Full distillation (paper), label: "authors' within paper ± 2 std"}
  - {column: "Full distillation (authors', fixed point)", paper: Full distillation (paper), label: "authors' fixed point within paper ± 2 std"}
n_learners: 20
n_episodes: 5
seed: 0
notes:
  - "Ours: 20 learners (or agents, or copies of the PPO policy) x 5 episodes per cell, actions sampled; std is across learners. (paper) columns: the paper's Table 4 (k = 64; mean ± std over 5 distillations or 5 RL agents; episodes per cell not stated), one decimal here (exact in the CSV/JSON)."
  - "distillhub's distillation exists for Reacher-v4 (20 min), InvertedDoublePendulum-v4 (39 min of training, 3,546 meta-epochs), Hopper-v4 (94 min, 7,853 meta-epochs), HalfCheetah-v4 (76 min, 10,100 meta-epochs) and Walker2d-v4 (104 min, 5,665 meta-epochs, the set of meta-epoch 4,725); RL (PPO) for the same five, each on the training time of its distillation (Reacher 20 min; InvertedDoublePendulum 39 min; Hopper 94 min; HalfCheetah 76 min) except Walker2d (62 min, 3,666 epochs, stopped early to free a core); epochs in the CSV/JSON notes: each one run on one core of this 2-core CPU (budgets in eval/distillation/*/run.json). Ant, Humanoid and HumanoidStandup have short first runs, not bundled (their run.json's final 20 x 5 at seed 0, the set chosen at the selection seed 1234): PPMO Ant 35 min (1,811 meta-epochs), Humanoid 20 min (983), HumanoidStandup 8 min; PPO Ant 25 min (1,161 epochs), Humanoid 15 min (685), HumanoidStandup 15 min. At these budgets the distilled sets are at the random agent's level (the curves in eval/distillation/ant-k64/ etc.; docs/experiments.md projects what longer runs need)."
  - "The authors' datasets ship no observation statistics, so two estimates of them each have a column: Full distillation (authors'), a 1000-step warm-up with a running normaliser, then frozen; (authors', fixed point), the learners' own fixed point (--obs-norm fixed-point: re-estimated from the states the trained learners visit until it moves less than 1%, see eval/mujoco_fixed_point.yaml, whose numbers these are to the last digit). The fixed point is better on Ant, HumanoidStandup and InvertedDoublePendulum, worse on Hopper, Humanoid and Walker2d; the warm-up lands within the paper on no environment, the fixed point on one (Ant)."
  - "'within paper ± 2 std': |ours - paper mean| <= 2 x the paper's std for that column."
rows:
  - label: Ant-v4
    cells:
      Random: {random: ant}
      Random (paper): {paper: {mean: -52, std: 88}}
      RL (PPO): {run: distillation/ppo-ant-v4}
      RL (PPO) (paper): {paper: {mean: 3980, std: 669}}
      Full distillation (distillhub): {run: distillation/ant-k64}
      Full distillation (authors'): {dataset: rl2sl/ant-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/ant-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 3115, std: 319}}
  - label: HalfCheetah-v4
    cells:
      Random: {random: halfcheetah}
      Random (paper): {paper: {mean: -282, std: 79}}
      RL (PPO): {run: distillation/ppo-halfcheetah-v4}
      RL (PPO) (paper): {paper: {mean: 1908, std: 1347}}
      Full distillation (distillhub): {dataset: distillhub/halfcheetah-k64}
      Full distillation (authors'): {dataset: rl2sl/halfcheetah-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/halfcheetah-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 2226, std: 242}}
  - label: Hopper-v4
    cells:
      Random: {random: hopper}
      Random (paper): {paper: {mean: 21, std: 23}}
      RL (PPO): {run: distillation/ppo-hopper-v4}
      RL (PPO) (paper): {paper: {mean: 1441, std: 532}}
      Full distillation (distillhub): {dataset: distillhub/hopper-k64}
      Full distillation (authors'): {dataset: rl2sl/hopper-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/hopper-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 2168, std: 302}}
  - label: Humanoid-v4
    cells:
      Random: {random: humanoid}
      Random (paper): {paper: {mean: 123, std: 37}}
      RL (PPO): {run: distillation/ppo-humanoid-v4}
      RL (PPO) (paper): {paper: {mean: 631, std: 486}}
      Full distillation (distillhub): {run: distillation/humanoid-k64}
      Full distillation (authors'): {dataset: rl2sl/humanoid-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/humanoid-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 544, std: 32}}
  - label: HumanoidStandup-v4
    cells:
      Random: {random: humanoidstandup}
      Random (paper): {paper: {mean: 34034, std: 3028}}
      RL (PPO): {run: distillation/ppo-humanoidstandup-v4}
      RL (PPO) (paper): {paper: {mean: 104950, std: 53667}}
      Full distillation (distillhub): {run: distillation/humanoidstandup-k64}
      Full distillation (authors'): {dataset: rl2sl/humanoidstandup-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/humanoidstandup-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 138478, std: 6037}}
  - label: InvertedDoublePendulum-v4
    cells:
      Random: {random: inverteddoublependulum}
      Random (paper): {paper: {mean: 57, std: 16}}
      RL (PPO): {run: distillation/ppo-inverteddoublependulum-v4}
      RL (PPO) (paper): {paper: {mean: 7553, std: 1036}}
      Full distillation (distillhub): {dataset: distillhub/inverteddoublependulum-k64}
      Full distillation (authors'): {dataset: rl2sl/inverteddoublependulum-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/inverteddoublependulum-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 1235, std: 427}}
  - label: Reacher-v4
    cells:
      Random: {random: reacher}
      Random (paper): {paper: {mean: -42.95, std: 4.05}}
      RL (PPO): {run: distillation/ppo-reacher-v4}
      RL (PPO) (paper): {paper: {mean: -5.63, std: 0.22}}
      Full distillation (distillhub): {dataset: distillhub/reacher-k64}
      Full distillation (authors'): {dataset: rl2sl/reacher-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/reacher-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: -7.78, std: 0.57}}
  - label: Walker2d-v4
    cells:
      Random: {random: walker2d}
      Random (paper): {paper: {mean: 2.1, std: 5.1}}
      RL (PPO): {run: distillation/ppo-walker2d-v4}
      RL (PPO) (paper): {paper: {mean: 3537, std: 432}}
      Full distillation (distillhub): {dataset: distillhub/walker2d-k64}
      Full distillation (authors'): {dataset: rl2sl/walker2d-k64, obs_norm: warmup}
      "Full distillation (authors', fixed point)": {dataset: rl2sl/walker2d-k64, obs_norm: fixed-point}
      Full distillation (paper): {paper: {mean: 331.7, std: 117}}
