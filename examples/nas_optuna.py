"""Architecture search with Optuna's TPE sampler, scored by a distilled dataset, checked against RL.

TPE (seeded; multivariate with ``group=True``, so the width and activation, which only exist with a
hidden layer, are modelled for the depths that have them) searches a distillhub search space for the
architecture with the best one-step score: each trial trains a few learners of the suggested
architecture one SGD step on the dataset and scores them in the real environment. Random search gets
the same number of trials from the same space. At the end the top ``--top`` architectures each method
found are trained by PPO on the real environment (the fidelity study's ground truth: batched, cached in
``DISTILLHUB_CACHE/groundtruth``) and the two searches are compared on what RL says.

    pip install "distillhub[nas]"
    python examples/nas_optuna.py --dataset cartpole-2d-k3 --trials 100 --top 5 --ppo-steps 100000 --seeds 3 --jobs 2
"""

from __future__ import annotations

import argparse
import time
import warnings

import pandas as pd

import distillhub as dh
from distillhub.fidelity import PPOConfig, ground_truth, one_step_scores
from distillhub.fidelity.ppo import check_trainable


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default="cartpole-2d-k3", help="dataset whose one-step score is the objective")
    ap.add_argument("--space", default="mlp", help="search space: a built-in name or a YAML file (default: mlp)")
    ap.add_argument("--trials", type=int, default=100, help="trials per search method (default: 100)")
    ap.add_argument("--top", type=int, default=5, help="architectures per method checked against RL (default: 5)")
    ap.add_argument("--learners", type=int, default=20, help="one-step score: learners per architecture")
    ap.add_argument("--episodes", type=int, default=10, help="one-step score: episodes per learner")
    ap.add_argument("--seed", type=int, default=0, help="seed of TPE, of random search and of the one-step cells")
    ap.add_argument("--ppo-steps", type=int, default=100_000, help="ground truth: PPO steps per policy")
    ap.add_argument("--seeds", type=int, default=3, help="ground truth: PPO seeds per architecture")
    ap.add_argument("--gt-episodes", type=int, default=20, help="ground truth: episodes scoring each policy")
    ap.add_argument("--jobs", type=int, default=1, help="ground truth: worker processes (2 on a 2-core CPU)")
    ap.add_argument("--n-envs", type=int, default=PPOConfig.n_envs, help="ground truth: PPO environments per policy")
    ap.add_argument("--n-steps", type=int, default=PPOConfig.n_steps, help="ground truth: PPO steps per rollout")
    ap.add_argument("--minibatch", type=int, default=PPOConfig.minibatch, help="ground truth: PPO minibatch")
    args = ap.parse_args()

    try:
        import optuna
    except ImportError:
        raise SystemExit('this example needs Optuna: pip install "distillhub[nas]"') from None

    ds = dh.load(args.dataset)
    check_trainable(ds.task)  # the RL check at the end needs a trainer: fail now, not after the search
    space = dh.load_space(args.space)
    scores: dict[str, float] = {}  # one-step score per architecture id: a repeated suggestion costs nothing

    def one_step(spec) -> float:
        if str(spec) not in scores:
            scores[str(spec)] = one_step_scores(ds, [spec], n_learners=args.learners, n_episodes=args.episodes,
                                                seed=args.seed)[0]
        return scores[str(spec)]

    def objective(trial) -> float:
        spec = space.suggest(trial)
        trial.set_user_attr("spec", str(spec))
        return one_step(spec)

    start = time.perf_counter()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)  # multivariate/group are "experimental"
        sampler = optuna.samplers.TPESampler(seed=args.seed, multivariate=True, group=True)
    study = optuna.create_study(direction="maximize", sampler=sampler)
    study.optimize(objective, n_trials=args.trials)
    tpe = {t.user_attrs["spec"]: t.value for t in study.trials}
    tpe_s = time.perf_counter() - start
    start = time.perf_counter()
    rnd = {str(s): one_step(s) for s in space.sample(args.trials, seed=args.seed, unique=False)}
    rnd_s = time.perf_counter() - start

    def top(found: dict[str, float]) -> list[str]:
        return sorted(found, key=lambda s: -found[s])[: args.top]

    tops = {"TPE": top(tpe), "random": top(rnd)}
    config = PPOConfig(n_envs=args.n_envs, n_steps=args.n_steps, minibatch=args.minibatch)
    gt = ground_truth(ds.task, list(dict.fromkeys(tops["TPE"] + tops["random"])), seeds=args.seeds,
                      env_steps=args.ppo_steps, config=config, episodes=args.gt_episodes, jobs=args.jobs, progress=True)
    rl = gt.groupby("spec")["score"].mean()
    rows = [{"method": m, "rank": i + 1, "spec": s, "one-step": scores[s], "RL return": rl[s]}
            for m, specs in tops.items() for i, s in enumerate(specs)]
    table = pd.DataFrame(rows)
    print(f"{args.trials} trials each on {ds.name}, space `{space.name}` (TPE {tpe_s:.0f} s, random {rnd_s:.0f} s; "
          f"{len(tpe)} and {len(rnd)} distinct architectures); top {args.top} checked by PPO "
          f"({args.ppo_steps:,} steps x {args.seeds} seeds):")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.1f}"))
    summary = table.groupby("method").agg(best_one_step=("one-step", "max"), best_RL=("RL return", "max"),
                                          mean_RL_of_top=("RL return", "mean"))
    print()
    print(summary.loc[["TPE", "random"]].to_string(float_format=lambda v: f"{v:.1f}"))


if __name__ == "__main__":
    main()
