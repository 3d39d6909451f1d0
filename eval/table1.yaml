# Table 1 of the paper: N-D cart-pole datasets (the authors' published files) x learner distributions.
# Paths are relative to this file; the files are mirrored under ../shared/reference (never committed).
kind: table
title: "Table 1: N-D cart-pole, published datasets x learner distributions (mean ± std across learners)"
datasets:
  - {label: 1D k=2, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_1dcp_b2.pt}
  - {label: 1D k=512, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_1dcp_b512.pt}
  - {label: 2D k=3, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_2dcp_b3.pt}
  - {label: 2D k=512, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_2dcp_b512.pt}
  - {label: 3D k=4, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_3dcp_b4.pt}
  - {label: 3D k=512, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_3dcp_b512.pt}
  - {label: 4D k=5, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_4dcp_b5.pt}
  - {label: 4D k=512, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_4dcp_b512.pt}
  - {label: 5D k=6, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_5dcp_b6.pt}
  - {label: 5D k=512, source: ../../shared/reference/rl-to-sl-2025/ND_cartpole/distiller_sd_5dcp_b512.pt}
distributions: [lambda, ortho-1, xe, xe-1, random-h, random-L]
n_learners: 100
n_episodes: 100
seed: 0
notes:
  - "random-L is run as the authors ran it: 1..6 purely linear hidden layers of width 64 (no activation), orthogonal init."
  - "Paper, lambda column: 1D 495/500, 2D 365 ± 31.9 (k=3) and 350 ± 37.2 (k=512), 3D 264, 4D 127, 5D 87.5 (k_min)."
