"""``distillhub nasbench``: a tabular NAS benchmark built from a fidelity study's cached ground truth (``build``),
and search strategies replayed on it at no training cost (``replay``)."""

from __future__ import annotations

import argparse
import sys

from distillhub.commands.base import Command, Parser, check_output_file, check_output_folder, positive, seed

WRITES = ("nasbench.safetensors", "README.md")
"""What ``build`` puts in its folder."""
REPLAY_WRITES = (".md", ".csv", "-reach.csv", "-top-m.csv", "-trajectories.csv", ".png")
"""What ``replay -o PREFIX`` writes: PREFIX and each of these suffixes."""


def _items(kind: type, what: str):
    """An argparse type for a comma-separated list of ``kind`` values (``1,5,10``)."""
    def parse(text: str) -> list:
        try:
            values = [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}, got {text!r}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}, got {text!r}")
        return values
    return parse


def _build_args(p: Parser) -> None:
    p.add_argument("study", metavar="STUDY_YAML", help="a fidelity definition whose study has run (eval/fidelity_gt.yaml)")
    p.add_argument("-o", "--output", "--out", dest="out", metavar="DIR", required=True,
                   help="the benchmark folder to write (nasbench.safetensors and README.md; --out is the old spelling)")
    p.add_argument("--results-dir", metavar="DIR",
                   help="where the study's results were written (default: results/ beside the definition)")
    p.add_argument("--name", help="the benchmark's name on its card (default: nasbench-<study>)")


def _replay_args(p: Parser) -> None:
    from distillhub.fidelity.nasbench import DEFAULT_STRATEGIES, STRATEGIES

    p.add_argument("benchmark", metavar="DIR", help="a benchmark folder (distillhub nasbench build writes one)")
    p.add_argument("--strategies", type=_items(str, "strategy names"), default=list(DEFAULT_STRATEGIES),
                   metavar="S,S,...", help="which to replay (default: all): " + "; ".join(
                       f"{k}: {v}" for k, v in STRATEGIES.items()))
    p.add_argument("--replays", type=positive, default=20, metavar="R",
                   help="replay seeds (default 20); each draws which seed's run a strategy observes per architecture")
    p.add_argument("--seed", type=seed, default=0, help="base seed of the replays (default 0)")
    p.add_argument("--proxy", default="one_step",
                   help="the proxy screen and tpe rank by: any proxy of the benchmark (one_step, lr_calibrated, k_step, "
                   "n_params, synflow, ...; default one_step)")
    p.add_argument("--top-m", type=_items(int, "integers"), default=[], metavar="M,M,...",
                   help="also tabulate screen and tpe with PPO on their top m, for each m (1..N; the curves sweep "
                   "every m)")
    p.add_argument("--queries", type=positive, metavar="Q", help="tpe's proxy queries (default N / 2)")
    p.add_argument("--eta", type=positive, default=3, help="successive halving's reduction factor (default 3)")
    p.add_argument("--min-rollouts", type=positive, metavar="R",
                   help="rollouts to successive halving's first rung (default E / eta^3, at least 1)")
    p.add_argument("--target", type=float, default=5.0,
                   help="the regret (%%) whose PPO compute to reach is reported (default 5)")
    p.add_argument("--objective", choices=("return", "auc"), default="return",
                   help="an architecture's result: return (its final return at the budget, default) or auc (the area "
                        "under its PPO learning curve: how fast it learns); regret is measured in it")
    p.add_argument("--levels", type=_items(float, "numbers"), default=[], metavar="C,C,...",
                   help="PPO compute levels of the regret table, in full runs (default 0.25, 0.5, 1, 2, 5, ... up to N)")
    p.add_argument("-o", "--output", dest="out", metavar="PREFIX",
                   help="also write PREFIX.md, .csv, -reach.csv, -trajectories.csv (-top-m.csv with --top-m) and "
                   ".png (default: print the tables only)")


def _nasbench_args(p: Parser) -> None:
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION", parser_class=Parser)
    sub.add_parser("build", help="build a benchmark folder from a fidelity study's saved results and cached ground truth",
                   description="Read a fidelity study's saved results (eval/results/NAME-archs.csv, -settings.json: "
                   "the proxies) and every (architecture, seed) run of its ground-truth cache (score, learning curve, "
                   "seconds), and write them as a tabular benchmark: DIR/nasbench.safetensors and a README.md card "
                   "with its sha256. Nothing is trained: a study that has not run, or whose ground truth is not "
                   "cached, is one line naming the command that runs it.",
                   epilog="example: distillhub nasbench build eval/fidelity_gt.yaml -o runs/nasbench-gt",
                   build=_build_args)
    sub.add_parser("replay", help="replay search strategies on a benchmark: regret against PPO compute",
                   description="Replay search strategies on a tabular benchmark at no training cost: PPO-only random "
                   "search; successive halving, ASHA and Hyperband on the PPO learning curves (Optuna's pruners); "
                   "screening of every architecture by a proxy then PPO on the top m; Optuna TPE on the proxy then "
                   "PPO on its top m. PPO compute 1.0 is one full PPO run (one architecture, one seed, the whole "
                   "budget; a stopped run counts its share of rollouts); regret (%) = 100 x (best true mean return - "
                   "the incumbent's true mean return) / (best - random agent), the true mean over the benchmark's "
                   "seeds, while a strategy observes one seed's run per architecture (each replay draws which). "
                   "Prints the regret at PPO compute levels (median and 25-75% over replays) and the compute each "
                   "strategy needs to reach --target regret; -o PREFIX also writes the tables, every trajectory and "
                   "the plot.",
                   epilog="example: distillhub nasbench replay runs/nasbench-gt --replays 20 --top-m 1,5,10 "
                   "-o runs/nasbench-gt/replay",
                   build=_replay_args)


def run_nasbench(args: argparse.Namespace) -> int:
    from distillhub.errors import one_line

    if args.action == "build":
        from distillhub.experiments.nasbench import build_benchmark

        check_output_folder(args.out, inputs=[args.study], writes=WRITES)
        bench = build_benchmark(args.study, results_dir=args.results_dir, name=args.name)
        folder = bench.save(args.out)
        print(bench.summary())
        print(one_line(f"wrote {', '.join(WRITES)} in {folder}"), file=sys.stderr)
        return 0
    from distillhub.fidelity.nasbench import ReplaySettings, load_benchmark, replay

    if args.out:
        for suffix in REPLAY_WRITES:
            check_output_file(args.out + suffix, inputs=[args.benchmark])
    bench = load_benchmark(args.benchmark)
    settings = ReplaySettings(replays=args.replays, seed=args.seed, proxy=args.proxy, top_m=tuple(args.top_m),
                              queries=args.queries, eta=args.eta, min_rollouts=args.min_rollouts, target=args.target,
                              levels=tuple(args.levels), objective=args.objective)
    result = replay(bench, args.strategies, settings)
    print(result.markdown())
    if args.out:
        paths = result.write(args.out)
        print(one_line(f"wrote {', '.join(p.name for p in paths)} in {paths[0].parent}"), file=sys.stderr)
    return 0


NASBENCH = Command(
    "nasbench", help="a tabular NAS benchmark from a fidelity study's ground truth, and search replays on it",
    description="A fidelity study's cached ground truth (every architecture x seed: its PPO score and learning "
    "curve) and proxies, as a tabular NAS benchmark for RL (`build`), and search strategies replayed on it at no "
    "training cost, as regret against PPO compute (`replay`). See `distillhub nasbench build --help` and "
    "`distillhub nasbench replay --help`.",
    epilog="example: distillhub nasbench build eval/fidelity_gt.yaml -o runs/nasbench-gt, then distillhub nasbench "
    "replay runs/nasbench-gt --top-m 1,5 -o runs/nasbench-gt/replay",
    build=_nasbench_args, run=run_nasbench,
)
