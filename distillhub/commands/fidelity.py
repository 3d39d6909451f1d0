"""``distillhub fidelity``: does a dataset's one-step score rank architectures as RL training does?"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from distillhub.commands.base import (
    Command,
    Parser,
    add_executor_args,
    add_out_folder_arg,
    check_output_folder,
    executor_from,
)


def _fidelity_args(fi: Parser) -> None:
    import dataclasses

    from distillhub.distill.settings import PPOSettings, add_settings_arguments
    from distillhub.fidelity.ppo import PPO_FIELDS
    from distillhub.fidelity.study import FidelitySettings

    fi.add_argument("dataset", metavar="DATASET", help="a bundled name (cartpole-2d-k3), an artifact folder or .pt file")
    add_out_folder_arg(fi, "where to write the results (default: runs/fidelity-<dataset>)")
    fi.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    # a budget and a grid are parsed by the settings themselves, so a bad one is one line (exit 2), not a usage
    add_settings_arguments(fi, FidelitySettings, skip=("param_budget", "lr_grid"))
    fi.add_argument("--param-budget", metavar="N[:TOL]", dest="param_budget", default=None,
                    help="parameter-matched space: only architectures with N +- TOL parameters on the task "
                    "(TOL a fraction, default 0.15), drawn from the space's seed stream until --n-archs are found")
    fi.add_argument("--lr-grid", metavar="M,M,...", dest="lr_grid", default="default",
                    help="inner-lr calibration proxy: multipliers of the dataset's inner lr, each architecture "
                    "keeping its best one-step score (default 1/16,1/4,1,4,16: 4 more one-step evaluations; off: none)")
    add_settings_arguments(fi.add_argument_group("ground-truth PPO (defaults: distillhub rl cartpole's)"), PPOSettings,
                           skip=tuple(f.name for f in dataclasses.fields(PPOSettings) if f.name not in PPO_FIELDS))
    add_executor_args(fi, "ground truth's PPO chunks and the one-step cells (local: --jobs processes)", workers=False)


def run_fidelity(args: argparse.Namespace) -> int:
    from distillhub.distill.settings import settings_from_args
    from distillhub.errors import one_line, strip_control
    from distillhub.fidelity.ppo import PPOConfig
    from distillhub.fidelity.study import FidelitySettings, run_fidelity
    from distillhub.learners.space import load_space
    from distillhub.registry import load_dataset

    settings, ppo = settings_from_args(FidelitySettings, args), settings_from_args(PPOConfig, args)
    if settings.space:
        load_space(settings.space)  # a bad space fails before any dataset loads
    ds = load_dataset(args.dataset)
    # the folder is known (and checked against the dataset's files) before hours of ground truth
    out = Path(args.out) if args.out else Path("runs") / f"fidelity-{strip_control(ds.name).replace('/', '-')}"
    check_output_folder(out, inputs=[p for p in (args.dataset, getattr(ds, "path", None)) if p], writes=WRITES)
    result = run_fidelity(ds, settings, ppo=ppo, progress=not args.no_progress, executor=executor_from(args))
    paths = result.write(out)
    print(result.summary() + "\n\n" + result.table().to_string())
    print(one_line(f"wrote {', '.join(p.name for p in paths)} in {out}"), file=sys.stderr)
    return 0


WRITES = ("fidelity.md", "fidelity.csv", "fidelity.json", "fidelity-archs.csv", "fidelity.png")
"""What :meth:`~distillhub.fidelity.study.FidelityResult.write` puts in the folder."""


FIDELITY = Command(
    "fidelity", help="does the one-step score rank architectures as RL training does?",
    description="Sample architectures from a search space, score each by the dataset's one-step score and by "
    "baselines (parameter count, FLOPs, synflow, a random dataset of the same shape), train each by PPO on the "
    "real environment for a fixed budget with several seeds (batched on N-D cart-pole, one `distillhub rl` run per "
    "policy on MuJoCo and gym tasks; cached in DISTILLHUB_CACHE/groundtruth, "
    "shared by every dataset of the task), and report Spearman, Kendall tau-b, the partial Spearman given the "
    "parameter count, Spearman within parameter-count bins and within the top 5/10/20, top-1 % of best and "
    "regret@1 with 95% bootstrap intervals, for the return at the budget and the learning curve's area, beside "
    "the ground truth's noise ceiling, spread and share above the random agent (a noise ceiling below "
    "--min-ceiling is called too noisy to rank). Proxies beside the one-step score: the inner lr calibrated per "
    "architecture (--lr-grid), k SGD steps (--k-steps), longer episodes (--horizon) and two free combinations; "
    "--param-budget N[:TOL] keeps only architectures of about N parameters. Writes OUT/fidelity.md, .csv, .json, "
    "-archs.csv, -settings.json and .png.",
    epilog="example: distillhub fidelity cartpole-2d-k3 --space mlp --n-archs 200 --ppo-steps 100000 --seeds 3 "
    "--jobs 2",
    build=_fidelity_args, run=run_fidelity,
)
