# Atari distillation runs: the full record behind Table 2 (eval/table2.yaml), one row per experiment (the
# Atari PPMO and PPO runs in eval/distillation/, with the recipe in its label and its story in the notes).
# Table 2 shows, per game and encoder level, the best of these sets (the bundled one where there is one).
# Cells are the runs' own final evaluations (their eval/distillation/*/run.json: 16 or 8 learners x 1 full
# episode at seed 0 on the card's gymnasium pipeline, raw score); the random agent is evaluated here (reused
# from the saved results by `distillhub table eval/table2_runs.yaml --reuse`). The "epochs to convergence"
# rows are read from the runs' curves. Before this file existed these rows were eval/table2.yaml.
kind: comparison
title: "Atari distillation runs (the record behind Table 2): the Atari PPMO and PPO runs on a 2-core CPU, one core per run; mean ± std across learners x 1 episode at seed 0, learners x episodes, (meta-)epochs and training time in each cell"
columns: [random agent, RL, l=4, l=3, l=2, l=1, full]
convergence: true
details: [size, epochs, time]
n_learners: 16
n_episodes: 1
seed: 0
rows:
  - label: Space Invaders (k = 4)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k4-l4}
  - label: Space Invaders (k = 10, inner lr 3)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-lr3}
  - label: Centipede (k = 10)
    cells:
      random agent: {random: centipede}
      l=4: {run: distillation/centipede-k10-l4}
  - label: Centipede (k = 10, inner lr 3)
    cells:
      random agent: {random: centipede}
      l=4: {run: distillation/centipede-k10-l4-lr3}
  - label: Centipede (k = 10, inner lr 10, labels from 0, label lr 5e-3)
    cells:
      random agent: {random: centipede}
      l=4: {run: distillation/centipede-k10-l4-zeros}
  - label: Centipede (k = 10, inner lr 10, labels from 0, label lr 2e-2)
    cells:
      random agent: {random: centipede}
      RL: {run: distillation/ppo-centipede}
      l=4: {run: distillation/centipede-k10-l4-llr2e-2}
  - label: Centipede (k = 10, inner lr 10, labels from 0, label lr 2e-2, no entropy bonus)
    cells:
      random agent: {random: centipede}
      RL: {run: distillation/ppo-centipede}
      l=4: {run: distillation/centipede-k10-l4-ent0}
  - label: Space Invaders (k = 10, inner lr 3, labels from 0, label lr 2e-2, entropy 0.003, Adam eps 1e-8)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-ent3e-3}
  - label: Centipede trained on the score (k = 10, inner lr 10, labels from 0, label lr 2e-2, entropy 0.003, rewards x 0.01 unclipped), bundled as centipede-k10-l4
    cells:
      random agent: {random: centipede}
      RL: {run: distillation/ppo-centipede}
      l=4: {run: distillation/centipede-k10-l4-raw}
  - label: The same, seed 1 (stopped after 47 minutes)
    cells:
      random agent: {random: centipede}
      l=4: {run: distillation/centipede-k10-l4-raw-s1}
  - label: Space Invaders trained on the score (k = 10, inner lr 3, labels from 0, label lr 2e-2, entropy 0.003, Adam eps 1e-8, rewards x 0.05 unclipped)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-raw}
  - label: Space Invaders on the score, instances from 256 steps of play (k = 10, inner lr 3, labels from 0, label lr 2e-2, entropy 0.003, rewards x 0.05 unclipped)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-spread}
  - label: The same with Adam eps 1e-8
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-spread-eps8}
  - label: Space Invaders on the score, instances from play, encoder level 3 (k = 10, otherwise the same recipe)
    cells:
      random agent: {random: spaceinvaders}
      RL: {run: distillation/ppo-spaceinvaders}
      l=3: {run: distillation/spaceinvaders-k10-l3-spread}
  - label: The same, seed 1 (stopped after 38 minutes)
    cells:
      random agent: {random: spaceinvaders}
      l=3: {run: distillation/spaceinvaders-k10-l3-spread-s1}
  - label: Space Invaders on the score, instances from play, entropy 0.01 (k = 10, inner lr 3, labels from 0, label lr 2e-2, rewards x 0.05 unclipped; bfloat16 on a CPU with AMX, 117 minutes; l=3 started from that l=4 set, stopped after 26 minutes, 427 meta-epochs)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-spread-ent1}
      l=3: {run: distillation/spaceinvaders-k10-l3-ladder-ent1}
  - label: "Space Invaders, the same recipe, seed 1 (117 minutes, 2,079 meta-epochs; the set of meta-epoch 1,100 selected)"
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-spread-ent1-s1}
  - label: "Space Invaders, the same recipe, seed 2 (100 minutes, 1,786 meta-epochs; the set of meta-epoch 900 selected), bundled as spaceinvaders-k10-l4"
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-spread-ent1-s2}
  - label: Space Invaders on clipped rewards, instances from play (k = 10, inner lr 3, labels from a standard normal, entropy 0.01; stopped after 24 minutes)
    cells:
      random agent: {random: spaceinvaders}
      l=4: {run: distillation/spaceinvaders-k10-l4-lr3-play}
  - label: Pong, continuing episodes (k = 10, inner lr 3, labels from 0, label lr 2e-2, entropy 0.01; bfloat16 on a CPU with AMX)
    cells:
      random agent: {random: pong}
      RL: {run: distillation/ppo-pong}
      l=4: {run: distillation/pong-k10-l4}
  - label: Pong (k = 4), earlier pipeline
    cells:
      RL: {run: distillation/atari-ppo-pong}
      l=4: {run: distillation/atari-pong-k4-l4}
      l=3: {run: distillation/atari-pong-k4-l3}
      l=2: {run: distillation/atari-pong-k4-l2}
      l=1: {run: distillation/atari-pong-k4-l1}
      full: {run: distillation/atari-pong-k4}
notes:
  - "Table 2 (`eval/table2.yaml`, results `eval/results/table2.md`) is the paper-shaped summary of these rows: one row per game, the best set of each encoder level, and the paper's numbers beside ours. The bundled sets' cells there are their cards' results on an unseen evaluation seed (32 x 2); the cells here are each run's own final evaluation (16 or 8 x 1 at seed 0). The runs' stories are also in `docs/experiments.md` (Atari)."
  - "Space Invaders and Centipede: one PPMO run each at encoder level 4 with distillhub's current Atari training (continuing episodes on the gymnasium pipeline, rewards clipped to [-1, 1] for training, bfloat16 autocast, the encoder critic; 8 envs x 128 steps a rollout, 4 epochs of 4 minibatches), with the training time in each run's run.json: Space Invaders 85 minutes (917 meta-epochs, 0.94 million agent steps), Centipede 27 minutes (304 meta-epochs; stopped early, flat, to free the core for InvertedDoublePendulum), each on one core of a shared 2-core machine; the paper trained for hours on an A100. The card's dataset is the best periodic evaluation (8 learners x 1 episode capped at 4,000 steps, ale-vector in bfloat16), scored afresh with 16 x 1 full episodes."
  - "Space Invaders (k = 10, inner lr 3): 83 minutes (1,062 meta-epochs), best periodic evaluation at meta-epoch 200; run.json's 8 x 1: 353.1 ± 128.6, `distillhub eval` with 16 x 1: 280.3 ± 94.8 (95% CI 242-337; the target 350 is not reached, the random agent 166.9 ± 133.7). Its periodic scores stayed between 180 and 400 after meta-epoch 100."
  - "Centipede (k = 10, inner lr 3): the same training with an initial inner lr of 3, 83 minutes (1,028 meta-epochs, 1.05 million agent steps) on one core of the machine while other work shared it; its dataset is the best periodic evaluation (meta-epoch 700). Its run.json scores it with 8 learners x 1 episode (2,543 ± 1,547); `distillhub eval` with 16 x 1: 2,789 ± 1,696 (95% CI 2,114-3,848; the random agent 1,853 ± 995). Why 3: at inner lr 0.15 the outer updates hardly moved the policy (approx KL 0.001 per update, entropy 2.85 of 2.89 for 300 meta-epochs); probes of 6 meta-epochs put lr 3 in PPO's usual range (KL 0.005-0.02, clip fraction 0.2-0.3) and lr 30 into collapse. The entropy stayed near uniform for 380 meta-epochs, then fell to 1.2-2.2 as the return rose."
  - "Centipede (k = 10, inner lr 10, labels from 0, label lr 5e-3): `--inner-lr 10 --y-init zeros --label-lr 5e-3`, float32 (this CPU has no native bfloat16), 50 minutes of training (214 meta-epochs, 0.22 million agent steps; 12-20 s a meta-epoch with up to four processes on the 2 cores), stopped early because the periodic scores stayed flat (2,016, 1,947, 2,192, 2,114 at meta-epochs 50-200, 16 learners x 1 episode) and the entropy at 2.6-2.7 of 2.89. run.json's 8 x 1: 2,187.0 ± 600.3; `distillhub eval` with 16 x 1: 2,895.6 ± 1,459.5 (95% CI 2,273-3,710). Two shorter probes (inner lr 3 with label lr 1e-2 for 90 meta-epochs; inner lr 10 with label lr 2.5e-3 for 30) stayed as flat; inner lr 30 with label lr 2.5e-3 collapsed to one action within 13 meta-epochs (entropy 0.07, training return 1,100). The target of 4,000 is not reached; holding RIGHTFIRE alone scores 11,676 (`python benchmarks/atari_constant_actions.py`)."
  - "Centipede (k = 10, inner lr 10, labels from 0, label lr 2e-2): the row above with a label lr 4x larger, float32, 95 minutes of training (444 meta-epochs, 0.45 million agent steps, 12.8 s a meta-epoch beside one other run). The fire actions' mean label rose roughly linearly above the others' (0.06 at meta-epoch 27, 0.25 at 164, 0.74 at 274, 1.03 at 369), the entropy fell from 2.89 to 1.5-1.9 and the training return rose to 2,500-3,400 after meta-epoch 230; periodic scores (16 x 1) 2,034, 2,164, 2,192, 1,710, 2,237, 3,573, 2,957, 2,857 at meta-epochs 50-400, so the card's dataset is meta-epoch 300's. run.json's 8 x 1: 2,806.6 ± 1,757.4; `distillhub eval` with 16 x 1: 3,106.4 ± 2,484.8 (95% CI 2,172-4,725; 82 s), short of 4,000. A label lr of 4e-2 was a random walk for 152 meta-epochs (fire gap 0.17, labels of +-0.6 on movement actions; stopped). RL: PPO with alpha_a (`distillhub rl atari --game Centipede`, continuing episodes, the same 8 x 128 rollouts and 4 x 4 minibatches, float32) for 70 minutes of training on the other core (187 epochs, 0.19 million agent steps, 22.5 s an epoch: alpha_a's separate critic doubles the CNN work of PPMO's encoder critic); its final policy, 16 x 1: 3,336.1 ± 2,019.7 (95% CI 2,459-4,477; periodic scores 2,056, 1,911, 2,816 at epochs 50-150), so at this wall-clock budget PPO and PPMO level 4 are within each other's intervals and neither reaches 4,000."
  - "Centipede (k = 10, inner lr 10, labels from 0, label lr 2e-2, no entropy bonus): the label-lr 2e-2 row with `--ent-coef 0`, float32, 115 minutes of training (522 meta-epochs, 13.2 s each beside the Space Invaders run). Without the entropy bonus the policy sharpened sooner (entropy 2.1-2.3 of 2.89 by meta-epoch 200, where the bonus kept it at 2.8), but toward FIRE (+1.41) and UP (+1.37, which does not fire) rather than the DOWNFIRE that scores 9,412 held alone: DOWNFIRE rose to +0.65 by meta-epoch 300, then fell back to 0. Periodic scores (16 x 1, capped at 2,000 steps) 1,879, 2,337, 2,989, 3,027, 3,279, 2,193, 2,994, 2,518, 2,723, 2,523 at meta-epochs 50-500, so the card's dataset is meta-epoch 250's; `distillhub eval` with 16 x 1: 2,353.9 ± 1,125.7 (95% CI 1,851-2,954; 80 s), short of 4,000 and below the run with the bonus. The labels stayed one bias for every row (rows within 0.06)."
  - "Space Invaders (k = 10, inner lr 3, labels from 0, label lr 2e-2, entropy 0.003, Adam eps 1e-8): float32, 115 minutes of training (502 meta-epochs, 13.8 s each). With Adam's epsilon at 1e-8 the images and the encoder's fc layer (whose gradient's RMS, 1.6e-6 median, sat below the default 1e-5) move at Adam's full rate, and the labels' rows separated (spread 0.01 at meta-epoch 67, 0.41 at 403, 0.89 at 479), the first state-dependent labels of any Atari run here. Periodic scores 151, 91, 158, 163, 198, 204, 222, 252, 139, 121 at meta-epochs 50-500; the card's dataset is meta-epoch 400's, and `distillhub eval` with 16 x 1 gives 134.4 ± 140.8 (95% CI 84-237; 56 s), below the random agent: its periodic 252 did not hold on fresh episodes (the periodic evaluation plays ale-vector episodes capped at 2,000 steps, the final one gymnasium's full episodes). The target 350 is not reached; holding FIRE scores 285."
  - "Trained on the score (`--reward-clip 0 --reward-scale 0.01`; Space Invaders 0.05): every row above trained on rewards clipped to [-1, 1], which count each scoring event as 1. In Centipede the clipped reward a step ranks UPFIRE (0.102) and FIRE (0.093) above DOWNFIRE (0.089) and RIGHTFIRE (0.070), while the score a step ranks DOWNFIRE (8.4) first (`python benchmarks/atari_constant_actions.py`), and the no-bonus run did go to FIRE and UP. On the score, Centipede (otherwise the label-lr 2e-2 recipe with entropy 0.003; float32, 95 minutes of training, 408 meta-epochs, 14.0 s each beside another run) moved its labels onto the right-moving fire actions (the shipped dataset: UPRIGHTFIRE +1.92, DOWNRIGHTFIRE +1.46, RIGHTFIRE +1.18, UPFIRE +1.02; entropy 1.9-2.1 of 2.89 after meta-epoch 200) and the training return rose from 2,900 to 6,500-7,800; periodic scores (16 x 1, capped at 2,000 steps) 2,795, 2,506, 2,965, 3,561, 4,727, 4,863, 4,205, 6,131 at meta-epochs 50-400, and the card's dataset is the last one (meta-epoch 408). `distillhub eval centipede-k10-l4 --agents 16 --episodes 1`: 6,849.6 ± 3,856.6 (95% CI 5,195-9,072; 133 s), past issue 10's 4,000 (the meta-epoch-300 snapshot scored 5,584.2 ± 2,807.7 the same way). Seed 1, stopped after 47 minutes of training (206 meta-epochs) to free the core: periodic 2,699, 3,628, 5,764, 5,689; 16 x 1: 6,370.5 ± 3,405.3 (95% CI 4,671-7,981), with UPRIGHTFIRE (+1.42) and FIRE (+1.10) leading. The labels are one bias in both (rows within 0.09): the policy fires while moving right, as the one-button table predicts, without reading the screen. Space Invaders on the score (stopped after 52 minutes, 224 meta-epochs, when the entropy had fallen to 0.5): its labels went to RIGHTFIRE (+0.98) and it plays like that button held (270): 265.6 ± 39.4 (95% CI 247-285), above the random agent, short of 350."
  - "Centipede ran with an initial inner lr of 0.15 instead of 0.02: the inner step's MSE is a mean over k x A label entries, so with k = 10 and 18 actions the same lr moves the logits 7.5x less than with Space Invaders' k = 4 and 6 actions; at 0.02 a first run stayed at a uniform policy (entropy 2.85 of 2.89) for 160 meta-epochs."
  - "Pong: the earlier ladder (240 s per column, fresh episodes at every rollout, raw rewards, episodes capped at 1,500 steps, 8 learners x 1 episode), kept for the ladder's shape; at that budget nothing had learned Pong."
  - "Epochs to convergence: the first (meta-)epoch whose periodic evaluation reached 90% of the way from the run's first evaluation to its best."
  - "Instances from play (the two level-4 Space Invaders rows from play): every earlier Atari row started its k instances from the reset screen (8 reset frames and 2 one no-op later, exact copies in pairs), and with labels from 0 equal instances get equal gradients, so they stayed one instance: the Space Invaders run on the score ends with a mean cosine of 0.999 between its instances' encodings and 0.004 label std across instances (`python scripts/instance_diversity.py`), the bundled Centipede set 0.985 and 0.026, the authors' Space Invaders level 3 0.286 and 1.389. Drawing the instances from 256 steps of random play (start: mean pixel cosine 0.76), the same recipe (default Adam eps) trained 72 minutes (309 meta-epochs, 13.9 s each beside another run and, for its last 15 minutes, the CI): periodic scores 151, 186, 292, 260, 290, 285 at meta-epochs 50-300, labels whose rows differ (std 0.12 across instances, encodings' cosine 0.93); the card's dataset is meta-epoch 150's, 16 x 1: 290.0 ± 162.8 (95% CI 229-393), the best Space Invaders score on fresh episodes here, still short of 350, with the spread of a policy that does not play one button (the run from copies, which plays RIGHTFIRE: ± 39.4). With Adam eps 1e-8 (stopped after 58 minutes, 259 meta-epochs): 152.2 ± 126.7, at the random agent's level."
  - "Encoder level 3 and PPO on Space Invaders (the three rows after the level-4 ones from play): the from-play recipe at level 3 (the learner trains fc0 and the head; the authors' Space Invaders set is level 3), float32, 113 minutes of training (371 meta-epochs, 18.3 s each beside another run): periodic scores 234, 187, 225, 219, 239, 233, 231 at meta-epochs 50-350, flat from the first; the card's dataset is meta-epoch 250's, 16 x 1: 220.0 ± 42.1 (95% CI 201-243). Its labels drifted onto one bias (FIRE +0.94, LEFTFIRE +0.86, RIGHT -1.94; 0.06 std across instances, the encodings' cosine 0.64), the narrow spread of a held mix of buttons. Seed 1, stopped after 38 minutes (130 meta-epochs, 17.5 s each) to give its core to PPO: periodic 157 and 251, 16 x 1: 256.2 ± 142.5 (95% CI 201-347). RL: PPO with alpha_a and continuing episodes (`distillhub rl atari --game SpaceInvaders`, float32), 60 minutes of training (136 epochs of 26.6 s, 0.14 million agent steps): 168.8 ± 91.8 (95% CI 131-223), the random agent's level, so at this budget neither PPO nor PPMO reaches 350 on Space Invaders. The level-4 run from play, continued from 309 to 372 meta-epochs (periodic 276 at meta-epoch 350, encodings' cosine 0.93 to 0.98), did not pass its meta-epoch-150 snapshot; its row keeps the 309-epoch result."
  - "A CPU with AMX (the rows from Space Invaders with entropy 0.01 to Pong on continuing episodes): on a Xeon with native bfloat16 (AMX, AVX512-BF16) a level-4 meta-epoch took 3.2-3.4 s with two runs on the 2 cores (bfloat16 autocast), against 14-18 s in float32 on the CPU without it, so a 2-hour run is about 2,000 meta-epochs (2.1 million agent steps). Space Invaders on the score from instances of play with `--ent-coef 0.01` (three times the 0.003 of the rows above, whose entropy fell to 0.5): 117 minutes of training (2,069 meta-epochs, 3.38 s each); periodic scores (32 x 1, capped at 2,000 steps) 226, 224, 242, 217, 207, 212, 265, 247, 223, 294, 235, 237, 263, 254, 249, 251, 243, 196, 245, 283 at meta-epochs 100-2,000, the training return from 202 (meta-epochs 1-200) to 248 (the last 200), the entropy 1.2-1.6 of 1.79; the card's dataset is the last one (meta-epoch 2,069), and `distillhub eval` with 16 x 1 gives 331.6 ± 134.4 (95% CI 272-403; 18 s), the best Space Invaders score on fresh episodes here and above holding FIRE (285), still short of 350. Its labels differ across instances (std 2.01, the encodings' cosine 0.30; `python scripts/instance_diversity.py`), so it reads the screen, where every earlier run collapsed toward one bias. The clipped-reward inner-lr-3 recipe from instances of play (labels from a standard normal at the shared lr, so they hardly moved: std 0.94 across instances throughout), stopped after 24 minutes (452 meta-epochs) to give its core to Pong: periodic 193, 221, 246, 211; 16 x 1: 245.6 ± 169.8 (meta-epoch 300). Pong at level 4 on continuing episodes: 46 minutes of training (849 meta-epochs, 3.23 s each), periodic scores between -20.7 and -19.9, 16 x 1: -20.2 ± 1.1 (meta-epoch 800), the encodings collapsed (cosine 0.995); PPO on Pong (`distillhub rl atari --game Pong`, bfloat16) 30 minutes (369 epochs of 4.9 s, 0.38 million agent steps): -19.9 ± 0.7. At these budgets nothing learns Pong, as the issue expected. Two more seeds of the entropy-0.01 recipe, in a later session on the same kind of CPU (two runs on the 2 cores, 3.4-3.6 s a meta-epoch): seed 1, 117 minutes (2,079 meta-epochs), periodic 173-330, its best set (meta-epoch 1,100) 255.0 ± 117.2 at 16 x 1; seed 2, 100 minutes (1,786 meta-epochs), periodic 125-397, its best set (meta-epoch 900, periodic 397) 405.6 ± 166.7 (95% CI 330-497; labels std 1.05 across instances, encodings cosine 0.48), past issue 10's 350 and bundled as `distillhub/spaceinvaders-k10-l4`. Level 3 started from the seed-0 set (`--init-from`), stopped after 26 minutes (427 meta-epochs, 3.7 s each) to give its core to seed 2: periodic 148-173, 16 x 1: 235.3 ± 166.4."
