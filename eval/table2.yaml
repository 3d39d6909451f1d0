# Table 2 of the paper: Atari encoder rollback, one row per game. Columns: the random agent, RL (PPO with
# alpha_a), encoder levels l = 4, 3, 2, 1 and full distillation (l = 0), each with the paper's number beside
# ours. Each of our cells is the best distillhub set of that level for that game: the bundled one where there
# is one, read from its card ({card: ...}: the card's result, measured on an evaluation seed that took no part
# in choosing the set, never re-evaluated here), else the run's own final evaluation ({run: ...}: run.json).
# Every run behind these cells, one row per experiment, is in eval/table2_runs.yaml.
# Regenerate without the emulator: `distillhub table eval/table2.yaml --reuse` (the random-agent cells are
# copied from eval/results/table2.json; card and run cells are read from their files).
kind: comparison
title: "Table 2: Atari encoder rollback, one row per game: distillhub's best set of each level (mean ± std across learners; learners x episodes, meta-epochs and training time in each cell) beside the paper's numbers"
columns: [Random, RL, RL (paper), l = 4, l = 4 (paper), l = 3, l = 3 (paper), l = 2, l = 2 (paper), l = 1, l = 1 (paper), l = 0 (full), l = 0 (paper)]
convergence: true
details: [size, epochs, time]
n_learners: 16
n_episodes: 1
seed: 0
rows:
  - label: Space Invaders
    cells:
      Random: {random: spaceinvaders}
      RL: {run: distillation/ppo-spaceinvaders}
      l = 4: {card: distillhub/spaceinvaders-k10-l4, run: distillation/spaceinvaders-k10-l4-spread-ent1-s2}
      l = 4 (paper): {paper: {mean: 2123}}
      l = 3: {run: distillation/spaceinvaders-k10-l3-spread-s1}
  - label: Centipede
    cells:
      Random: {random: centipede}
      RL: {run: distillation/ppo-centipede}
      l = 4: {card: distillhub/centipede-k10-l4, run: distillation/centipede-k10-l4-raw}
      l = 2 (paper): {paper: {mean: 8266, std: 561, n_learners: 100, n_episodes: 100}}
      l = 0 (paper): {paper: {mean: 8042, std: 492, n_learners: 100, n_episodes: 100}}
  - label: Pong
    cells:
      Random: {random: pong}
      RL: {run: distillation/ppo-pong}
      l = 4: {run: distillation/pong-k10-l4}
      l = 4 (paper): {paper: {mean: 21.0}}
      l = 3: {run: distillation/atari-pong-k4-l3}
      l = 2: {run: distillation/atari-pong-k4-l2}
      l = 1: {run: distillation/atari-pong-k4-l1}
      l = 0 (full): {run: distillation/atari-pong-k4}
notes:
  - "Every run behind this table, one row per experiment with its recipe and what happened: `eval/table2_runs.yaml` (results `eval/results/table2_runs.md`), and the Atari section of `docs/experiments.md`."
  - "Ours: mean ± std across learners of each learner's mean raw score, actions sampled; in brackets the learners x episodes of the cell, the meta-epochs of its set ('meta-epoch 900 of 1,786': the snapshot that the run's selection kept; PPO: its epochs, final policy) and the run's training wall time."
  - "Which seed: the bundled sets (Space Invaders and Centipede, l = 4) show their card's result, 32 learners x 2 episodes at evaluation seed 100 (evaluation protocol v2), a seed that took no part in choosing the set: the runs keep their best periodic 32 x 1 evaluation at selection seed 1234 (`scripts/remeasure_atari_cards.py` measured them; the cell's note in the CSV/JSON says what the card records). Every other cell of ours is a run folder without its dataset files, so it cannot be evaluated again: it shows the run's own final evaluation from its run.json, 16 x 1 (8 x 1 for the Pong ladder at l = 3..0) at seed 0, also a seed that did not select it, but 16 or 8 episodes, not 64. The random agent: 16 x 1 uniform random actions at seed 0. RL: PPO with alpha_a, its final policy, 16 x 1 at seed 0."
  - "Which set: l = 4 of Space Invaders and Centipede are the bundled `distillhub/spaceinvaders-k10-l4` (run `spaceinvaders-k10-l4-spread-ent1-s2`) and `distillhub/centipede-k10-l4` (run `centipede-k10-l4-raw`). Where a level has several runs and none is bundled, the cell is the run whose periodic evaluation (the score that selected each run's set) was best, not the best final score: Space Invaders l = 3 `spaceinvaders-k10-l3-spread-s1` (periodic 251 of three level-3 runs), Pong l = 4 `pong-k10-l4` (periodic -19.9, against -20.3 for the k = 4 ladder's level 4), RL on Pong `ppo-pong`. Pong l = 3, 2, 1 and 0 are the earlier k = 4 ladder (`atari-pong-k4-l3` ... `atari-pong-k4`: 4 minutes a level, fresh episodes at every rollout, episodes capped at 1,500 steps), kept for the ladder's shape."
  - "Space Invaders at l = 4 falls below 350 on the unseen seed: 349.5 ± 86.1 at 32 x 2, seed 100 (95% CI 321.2-380.8), where its run's selection evaluation said 397 and its earlier card 405.6 (16 x 1 at seed 0); the check seeds 101, 102 and 8 gave 336.0, 322.0 and 322.9 at 32 x 2, inside that interval. The paper reports 2,123. Centipede at l = 4 on the same protocol: 6,292.5 ± 2,593.4 (95% CI 5,471.0-7,272.0; its earlier card 6,849.6 at 16 x 1, seed 0), check seeds 101, 102 and 8 at 5,913.9, 6,993.8 and 6,099.1, inside it."
  - "(paper) columns: the paper's Table 2 as far as this project's sources quote it (SPEC.md gives no Table 2 numbers): Centipede l = 2 8,266 ± 561 and full distillation 8,042 ± 492 (100 learners x 100 episodes, quoted in issue 4 and `eval/atari_published.yaml`), Space Invaders l = 4 2,123 and Pong l = 4 21.0 (quoted in issue 35, without a std). '—' where no source here gives the paper's number, so no cell pairs our number with a paper std and there is no within-2-std count as in Table 4."
  - "Ms. Pac-Man has no row: no run of it here yet (issue 35 plans its random, PPO and level-4 cells). The authors' published Atari sets (Centipede full and l = 1-3, Space Invaders l = 3) are scored in `eval/atari_published.yaml`; this table is distillhub's own distillations."
  - "Budgets: each of our runs trained on one core of a shared 2-core CPU, from 4 minutes a level (the Pong ladder) to 100 minutes (every run's in `eval/table2_runs.yaml` and its run.json); the paper trained 8,000 meta-epochs per Atari run on an A100."
  - "Epochs to convergence: the first (meta-)epoch whose periodic evaluation reached 90% of the way from the run's first evaluation to its best (for a bundled set, the curve of the run that made it)."
