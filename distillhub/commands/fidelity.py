"""``distillhub fidelity``: does a dataset's one-step score rank architectures as RL training does?"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from distillhub.commands.base import Command, Parser, add_executor_args, executor_from


def _fidelity_args(fi: Parser) -> None:
    import dataclasses

    from distillhub.distill.settings import PPOSettings, add_settings_arguments
    from distillhub.fidelity.ppo import PPO_FIELDS
    from distillhub.fidelity.study import FidelitySettings

    fi.add_argument("dataset", metavar="DATASET", help="a bundled name (cartpole-2d-k3), an artifact folder or .pt file")
    fi.add_argument("--out", metavar="DIR", help="where to write the results (default: runs/fidelity-<dataset>)")
    fi.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    add_settings_arguments(fi, FidelitySettings)
    add_settings_arguments(fi.add_argument_group("ground-truth PPO (defaults: distillhub rl cartpole's)"), PPOSettings,
                           skip=tuple(f.name for f in dataclasses.fields(PPOSettings) if f.name not in PPO_FIELDS))
    add_executor_args(fi, "ground truth's PPO chunks and the one-step cells (local: --jobs processes)", workers=False)


def run_fidelity(args: argparse.Namespace) -> int:
    from distillhub.distill.settings import settings_from_args
    from distillhub.fidelity.ppo import PPOConfig
    from distillhub.fidelity.study import FidelitySettings, run_fidelity

    settings, ppo = settings_from_args(FidelitySettings, args), settings_from_args(PPOConfig, args)
    result = run_fidelity(args.dataset, settings, ppo=ppo, progress=not args.no_progress, executor=executor_from(args))
    out = Path(args.out) if args.out else Path("runs") / f"fidelity-{result.dataset.replace('/', '-')}"
    paths = result.write(out)
    print(result.summary() + "\n\n" + result.table().to_string())
    print(f"wrote {', '.join(p.name for p in paths)} in {out}", file=sys.stderr)
    return 0


FIDELITY = Command(
    "fidelity", help="does the one-step score rank architectures as RL training does?",
    description="Sample architectures from a search space, score each by the dataset's one-step score and by "
    "baselines (parameter count, FLOPs, synflow, a random dataset of the same shape), train each by PPO on the "
    "real environment for a fixed budget with several seeds (batched on N-D cart-pole, one `distillhub rl` run per "
    "policy on MuJoCo and gym tasks; cached in DISTILLHUB_CACHE/groundtruth, "
    "shared by every dataset of the task), and report Spearman, Kendall tau-b, Spearman within the top 5/10/20, "
    "top-1 %% of best and regret@1 with 95%% bootstrap intervals, beside the ground truth's noise ceiling. "
    "Writes OUT/fidelity.md, .csv, .json, -archs.csv and .png.",
    epilog="example: distillhub fidelity cartpole-2d-k3 --space mlp --n-archs 200 --ppo-steps 100000 --seeds 3 "
    "--jobs 2",
    build=_fidelity_args, run=run_fidelity,
)
