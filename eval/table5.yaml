# Table 5 of the paper (appendix): the architecture grid on the published 2-D k=3 dataset.
kind: arch-grid
title: "Table 5: architecture grid on the published 2D k=3 dataset (mean score; rows as the paper labels them)"
datasets:
  - {label: 2D k=3, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_2dcp_b3.pt}
grid: "L=0..5,h=32..256"
learner: "mlp(act=linear,init=orthogonal)"
paper_rows: true
n_learners: 100
n_episodes: 100
seed: 0
notes:
  - "As the authors' code ran it: purely linear networks (no activation), orthogonal init (gain sqrt 2, output 0.01)."
  - "Row L has L + 1 hidden layers of width h (the paper counts hidden layers after the first); row 0 is in -> h -> out."
  - "Paper: row 0 about 93, row 1 about 490, row 2 exactly 500 for every width."
