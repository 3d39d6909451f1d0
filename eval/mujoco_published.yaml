# The eight MuJoCo datasets the paper's authors published, evaluated with estimated normalisation.
# Their files carry no observation statistics, so each cell first runs a 1000-step warm-up with a
# running normaliser (using the trained learners), freezes it, then scores.
kind: table
title: "Published MuJoCo datasets (k=64, -v4): lambda Gaussian learners vs the uniform random agent (mean ± std across learners)"
mirror: ../../shared/reference/rl-to-sl-2025
datasets:
  - {label: Ant, source: rl2sl/ant-k64}
  - {label: HalfCheetah, source: rl2sl/halfcheetah-k64}
  - {label: Hopper, source: rl2sl/hopper-k64}
  - {label: Humanoid, source: rl2sl/humanoid-k64}
  - {label: HumanoidStandup, source: rl2sl/humanoidstandup-k64}
  - {label: InvertedDoublePendulum, source: rl2sl/inverteddoublependulum-k64}
  - {label: Reacher, source: rl2sl/reacher-k64}
  - {label: Walker2d, source: rl2sl/walker2d-k64}
distributions: [lambda]
random_agent: true
obs_norm: warmup
n_learners: 20
n_episodes: 5
seed: 0
notes:
  - "Observation normalisation estimated by a 1000-step warm-up with a running normaliser, then frozen (the authors did not save their statistics)."
  - "The paper's own Random / RL / distilled numbers for these environments are not in this project's sources, so they are not shown beside ours."
