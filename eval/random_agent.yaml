# The uniform random agent on every N-D cart-pole (the paper's random baseline).
kind: random-agent
title: "Random agent: uniform random actions on N-D cart-pole (mean ± std across agents of 100-episode means)"
tasks: [cartpole-1d, cartpole-2d, cartpole-3d, cartpole-4d, cartpole-5d]
n_learners: 100
n_episodes: 100
seed: 0
