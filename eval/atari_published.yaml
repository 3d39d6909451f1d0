# The authors' published Atari datasets that ship their encoders: Centipede (k = 10) full distillation
# and encoder levels 1-3, Space Invaders (k = 4) level 3, beside the paper's numbers where this project
# has them (Centipede full and level 2, quoted from issue #4: 100 learners x 100 episodes on an A100). Ours: 16 learners x
# 1 episode on the 2-core CPU, once as the card says (float32, the gymnasium pipeline the authors
# used) and once the fast way (bfloat16 on ale-vector: `distillhub eval --precision bfloat16
# --pipeline ale-vector`). The seconds column is each cell's wall time.
kind: comparison
title: "Published Atari datasets (Centipede k=10, Space Invaders k=4), lambda learners: mean ± std across learners"
mirror: ../../shared/reference/rl-to-sl-2025
columns: [paper (100 x 100), "float32, gymnasium (the card's)", "bfloat16, ale-vector", random agent]
n_learners: 16
n_episodes: 1
seed: 0
notes:
  - "16 learners x 1 episode per distillhub cell (the paper: 100 x 100), actions sampled, raw game score, no step cap; std is across learners."
  - "The paper's numbers for Centipede levels 1 and 3 and for Space Invaders are not in this project's sources; the random agent plays 16 x 1 episodes with uniform actions."
  - "bfloat16 plays the trained CNNs in bfloat16 (trained in float32); ale-vector plays the authors' gymnasium-made sets through ale-py's C++ emulators (the same frames except right after a reset)."
rows:
  - label: Centipede, full distillation
    cells:
      paper (100 x 100): {paper: {mean: 8042, std: 492, n_learners: 100, n_episodes: 100}}
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10, precision: bfloat16, pipeline: ale-vector}
      random agent: {random: centipede}
  - label: Centipede, encoder level 1
    cells:
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10-l1}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10-l1, precision: bfloat16, pipeline: ale-vector}
  - label: Centipede, encoder level 2
    cells:
      paper (100 x 100): {paper: {mean: 8266, std: 561, n_learners: 100, n_episodes: 100}}
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10-l2}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10-l2, precision: bfloat16, pipeline: ale-vector}
  - label: Centipede, encoder level 3
    cells:
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10-l3}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10-l3, precision: bfloat16, pipeline: ale-vector}
  - label: Space Invaders, encoder level 3
    cells:
      "float32, gymnasium (the card's)": {dataset: rl2sl/spaceinvaders-k4-l3}
      "bfloat16, ale-vector": {dataset: rl2sl/spaceinvaders-k4-l3, precision: bfloat16, pipeline: ale-vector}
      random agent: {random: spaceinvaders}
