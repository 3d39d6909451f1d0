# Table 3 of the paper: cost. Seconds per RL epoch and per distillation meta-epoch (training time
# only, from each run's own clock), seconds to initialise and train one learner one step when 16
# are trained together (measured by the run on its final dataset), iterations and datapoints (RL:
# environment steps it trained on; distillation: the k instances a learner trains on).
kind: cost
title: "Table 3: cost on this machine (Space Invaders l = 4 and 3, Centipede l = 4, the Pong k = 4 ladder, Reacher-v4 k = 64; training time only)"
runs:
  - {label: "Space Invaders PPMO l=4", run: distillation/spaceinvaders-k4-l4}
  - {label: "Centipede PPMO l=4", run: distillation/centipede-k10-l4}
  - {label: "Centipede PPMO l=4, inner lr 3", run: distillation/centipede-k10-l4-lr3}
  - {label: "Centipede PPMO l=4, inner lr 10, labels from 0 (float32, CPU without native bfloat16)", run: distillation/centipede-k10-l4-zeros}
  - {label: "Centipede PPMO l=4, inner lr 10, labels from 0, label lr 2e-2 (float32)", run: distillation/centipede-k10-l4-llr2e-2}
  - {label: "Centipede PPMO l=4, label lr 2e-2, no entropy bonus (float32)", run: distillation/centipede-k10-l4-ent0}
  - {label: "Centipede RL (PPO, alpha_a, float32)", run: distillation/ppo-centipede}
  - {label: "Space Invaders PPMO l=4, k=10, inner lr 3", run: distillation/spaceinvaders-k10-l4-lr3}
  - {label: "Space Invaders PPMO l=4, k=10, label lr 2e-2, entropy 0.003, Adam eps 1e-8 (float32)", run: distillation/spaceinvaders-k10-l4-ent3e-3}
  - {label: "Centipede PPMO l=4 on the score (rewards x 0.01, float32), bundled", run: distillation/centipede-k10-l4-raw}
  - {label: "Centipede PPMO l=4 on the score, seed 1 (float32)", run: distillation/centipede-k10-l4-raw-s1}
  - {label: "Space Invaders PPMO l=4 on the score (rewards x 0.05, float32)", run: distillation/spaceinvaders-k10-l4-raw}
  - {label: "Space Invaders PPMO l=4 on the score, instances from play (float32)", run: distillation/spaceinvaders-k10-l4-spread}
  - {label: "Space Invaders PPMO l=4 on the score, instances from play, Adam eps 1e-8 (float32)", run: distillation/spaceinvaders-k10-l4-spread-eps8}
  - {label: "Space Invaders PPMO l=3 on the score, instances from play (float32)", run: distillation/spaceinvaders-k10-l3-spread}
  - {label: "Space Invaders PPMO l=3 on the score, instances from play, seed 1 (float32)", run: distillation/spaceinvaders-k10-l3-spread-s1}
  - {label: "Space Invaders RL (PPO, float32)", run: distillation/ppo-spaceinvaders}
  - {label: "Space Invaders PPMO l=4 on the score, instances from play, entropy 0.01 (bfloat16, CPU with AMX)", run: distillation/spaceinvaders-k10-l4-spread-ent1}
  - {label: "Space Invaders PPMO l=4 on the score, instances from play, entropy 0.01, seed 1 (bfloat16, CPU with AMX)", run: distillation/spaceinvaders-k10-l4-spread-ent1-s1}
  - {label: "Space Invaders PPMO l=4 on the score, instances from play, entropy 0.01, seed 2 (bfloat16, CPU with AMX)", run: distillation/spaceinvaders-k10-l4-spread-ent1-s2}
  - {label: "Space Invaders PPMO l=3 from the l=4 set (--init-from, bfloat16, CPU with AMX)", run: distillation/spaceinvaders-k10-l3-ladder-ent1}
  - {label: "Space Invaders PPMO l=4, clipped rewards, instances from play (bfloat16, CPU with AMX)", run: distillation/spaceinvaders-k10-l4-lr3-play}
  - {label: "Pong PPMO l=4, k=10, continuing episodes (bfloat16, CPU with AMX)", run: distillation/pong-k10-l4}
  - {label: "Pong RL (PPO, continuing episodes, bfloat16, CPU with AMX)", run: distillation/ppo-pong}
  - {label: "Pong RL (PPO)", run: distillation/atari-ppo-pong}
  - {label: "Pong PPMO l=4", run: distillation/atari-pong-k4-l4}
  - {label: "Pong PPMO l=3", run: distillation/atari-pong-k4-l3}
  - {label: "Pong PPMO l=2", run: distillation/atari-pong-k4-l2}
  - {label: "Pong PPMO l=1", run: distillation/atari-pong-k4-l1}
  - {label: "Pong PPMO full", run: distillation/atari-pong-k4}
  - {label: "Reacher-v4 RL (PPO)", run: distillation/ppo-reacher-v4}
  - {label: "Reacher-v4 PPMO full", run: distillation/reacher-k64}
  - {label: "InvertedDoublePendulum-v4 PPMO full", run: distillation/inverteddoublependulum-k64}
notes:
  - "Measured on the hardware named in each row (the runs' run.json), torch on one CPU thread; the paper's numbers are from an A100."
  - "Two runs shared the 2-core machine at times, so per-epoch seconds include some contention; the Space Invaders and Centipede runs shared it with other work throughout (load average 3-7 on 2 cores)."
  - "Space Invaders / Centipede rows: 8 envs x 128 steps a meta-epoch (1,024 agent steps, continuing episodes), bfloat16 autocast, the encoder critic. The Pong rows are the earlier pipeline (8 x 64 steps, float32, a separate critic, fresh episodes each rollout). Before/after on the same machine and game: eval/results/bench_atari_train.md (`python benchmarks/bench_atari_train.py`)."
