# Table 2 of the paper: Atari encoder rollback. Columns: the random agent, RL (PPO with alpha_a),
# encoder levels l = 4, 3, 2, 1 and full distillation (l = 0), each level started from the level above.
# Cells are the runs' own final evaluations (their eval/distillation/*/run.json: 16 learners x 1 full
# episode on the card's gymnasium pipeline, raw score); the random agent is evaluated here. The
# "epochs to convergence" rows are read from the runs' curves.
kind: comparison
title: "Table 2: Atari encoder rollback distilled on a 2-core CPU (one core per run; mean ± std across 16 learners x 1 episode)"
columns: [random agent, RL, l=4, l=3, l=2, l=1, full]
convergence: true
n_learners: 16
n_episodes: 1
seed: 0
rows:
  - label: Space Invaders (k = 4)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k4-l4}
  - label: Centipede (k = 10)
    cells:
      random agent: {random: centipede}
      l=4: {run: distillation/centipede-k10-l4}
  - label: Pong (k = 4), earlier pipeline
    cells:
      RL: {run: distillation/atari-ppo-pong}
      l=4: {run: distillation/atari-pong-k4-l4}
      l=3: {run: distillation/atari-pong-k4-l3}
      l=2: {run: distillation/atari-pong-k4-l2}
      l=1: {run: distillation/atari-pong-k4-l1}
      full: {run: distillation/atari-pong-k4}
notes:
  - "Space Invaders and Centipede: one PPMO run each at encoder level 4 with distillhub's current Atari training (continuing episodes on the gymnasium pipeline, rewards clipped to [-1, 1] for training, bfloat16 autocast, the encoder critic; 8 envs x 128 steps a rollout, 4 epochs of 4 minibatches), with the training time in each run's run.json: Space Invaders 85 minutes (917 meta-epochs, 0.94 million agent steps), Centipede 27 minutes (304 meta-epochs; stopped early, flat, to free the core for InvertedDoublePendulum), each on one core of a shared 2-core machine; the paper trained for hours on an A100. The card's dataset is the best periodic evaluation (8 learners x 1 episode capped at 4,000 steps, ale-vector in bfloat16), scored afresh with 16 x 1 full episodes."
  - "Centipede ran with an initial inner lr of 0.15 instead of 0.02: the inner step's MSE is a mean over k x A label entries, so with k = 10 and 18 actions the same lr moves the logits 7.5x less than with Space Invaders' k = 4 and 6 actions; at 0.02 a first run stayed at a uniform policy (entropy 2.85 of 2.89) for 160 meta-epochs."
  - "Pong: the earlier ladder (240 s per column, fresh episodes at every rollout, raw rewards, episodes capped at 1,500 steps, 8 learners x 1 episode), kept for the ladder's shape; at that budget nothing had learned Pong."
  - "Epochs to convergence: the first (meta-)epoch whose periodic evaluation reached 90% of the way from the run's first evaluation to its best."
