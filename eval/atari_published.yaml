# The authors' published Centipede datasets (k = 10): full distillation and encoder level 2, beside the
# paper's numbers (quoted from issue #4: 100 learners x 100 episodes on an A100). Ours: 16 learners x
# 1 episode on the 2-core CPU, once as the card says (float32, the gymnasium pipeline the authors
# used) and once the fast way (bfloat16 on ale-vector: `distillhub eval --precision bfloat16
# --pipeline ale-vector`). The seconds column is each cell's wall time.
kind: comparison
title: "Published Centipede datasets (k=10), lambda learners: mean ± std across learners"
mirror: ../../shared/reference/rl-to-sl-2025
columns: [paper (100 x 100), "float32, gymnasium (the card's)", "bfloat16, ale-vector"]
n_learners: 16
n_episodes: 1
seed: 0
notes:
  - "16 learners x 1 episode per distillhub cell (the paper: 100 x 100), actions sampled, raw game score, no step cap; std is across learners."
  - "bfloat16 plays the trained CNNs in bfloat16 (trained in float32); ale-vector plays the authors' gymnasium-made sets through ale-py's C++ emulators (the same frames except right after a reset)."
rows:
  - label: Centipede, full distillation
    cells:
      paper (100 x 100): {paper: {mean: 8042, std: 492, n_learners: 100, n_episodes: 100}}
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10, precision: bfloat16, pipeline: ale-vector}
  - label: Centipede, encoder level 2
    cells:
      paper (100 x 100): {paper: {mean: 8266, std: 561, n_learners: 100, n_episodes: 100}}
      "float32, gymnasium (the card's)": {dataset: rl2sl/centipede-k10-l2}
      "bfloat16, ale-vector": {dataset: rl2sl/centipede-k10-l2, precision: bfloat16, pipeline: ale-vector}
