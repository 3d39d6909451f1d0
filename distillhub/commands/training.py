"""``distillhub distill`` (PPMO) and ``distillhub rl`` (the PPO baseline), one sub-command per task family."""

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
from distillhub.errors import one_line

# family -> (what it is, an example command), for the built-in families' --help; any other registered
# family (the generic gymnasium one, a plug-in's) is described by its own `summary`
FAMILY_HELP = {
    "cartpole": ("N-D cart-pole", "distillhub distill cartpole --dims 2 --k 3 --time-budget-s 1500"),
    "atari": ("an ALE game with the paper's preprocessing (alpha_a learners, optional encoder)",
              "distillhub distill atari --game pong --k 4 --encoder-level 4"),
    "mujoco": (("a gymnasium MuJoCo environment (Gaussian learners, running observation normalisation "
                "frozen into the dataset)"), "distillhub distill mujoco --env Reacher-v4 --k 64 --time-budget-s 2700"),
    "gym": (("any gymnasium environment with a flat Box observation and a Discrete or Box action space "
             "(MLP learners)"), "distillhub distill gym --env Acrobot-v1 --k 4"),
}


def _add_families(p: Parser, settings: type, *, help_fmt: str, desc_fmt: str, out_default: str) -> None:
    """One sub-parser per registered task family, each with ``settings``' fields as flags at that family's
    defaults."""
    from distillhub.distill.settings import add_settings_arguments
    from distillhub.families import families

    subparsers = p.add_subparsers(dest="family", required=True, metavar="FAMILY", parser_class=Parser)
    for fam in families():
        what, example = FAMILY_HELP.get(fam.name, (fam.summary or fam.name, ""))
        description = desc_fmt.format(what=what, example=example)
        f = subparsers.add_parser(fam.name, help=help_fmt.format(what=what),
                                  description=description if example else description.partition(" Example:")[0])
        add_out_folder_arg(f, f"run folder (default: {out_default})", metavar="OUT")
        f.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
        f.add_argument("--no-progress", action="store_true", help="hide the progress bar")
        add_settings_arguments(f, settings, family=fam.name)
        f.add_argument("--seeds", metavar="SEEDS",
                       help="several runs, one per seed (0..4 or 0,2,5), each in its own folder OUT-s<seed> and "
                       "resumable there; with --executor ray they run as Ray tasks, one CPU (--threads) each")
        if any(a.dest == "encoder_level" for a in f._actions) and settings.__name__ == "PPMOSettings":
            f.add_argument("--ladder", metavar="LEVELS",
                           help="Table 2's encoder ladder: PPMO at each encoder level in turn (4..0), each level "
                           "started from the dataset of the level above (--init-from), in OUT-l<level>; a chain of "
                           "dependent tasks under --executor ray")
        add_executor_args(f, "runs of --seeds or --ladder")


def _distill_args(d: Parser) -> None:
    from distillhub.distill.settings import PPMOSettings

    _add_families(d, PPMOSettings, help_fmt="distil {what}", desc_fmt="PPMO on {what}. Example: {example}",
                  out_default="runs/<dataset name>")


def _rl_args(r: Parser) -> None:
    from distillhub.distill.settings import PPOSettings

    _add_families(r, PPOSettings, help_fmt="PPO on {what}", desc_fmt="PPO on {what}.", out_default="runs/ppo-<task>")


RUN_FILES = ("checkpoint.pt", "curves.csv", "curves.png", "dataset", "run.json", "sessions.json")
"""What a run writes in its folder (:mod:`distillhub.distill.runlog`): checked against the inputs first."""


def run_distill(args: argparse.Namespace) -> int:
    import dataclasses

    from distillhub.distill.ppmo import PPMORun, default_name, task_of
    from distillhub.distill.settings import PPMOSettings, check_run, settings_from_args

    settings = settings_from_args(PPMOSettings, args, family=args.family)
    _check_many(args)  # bad --seeds/--ladder/--ray-address before a run builds its environments
    task = task_of(settings)
    check_run(settings, task)  # its memory estimate, before the folder or an environment exists
    out = Path(args.out) if args.out else Path("runs") / default_name(
        dataclasses.replace(settings, k=settings.k or task.k_min), task)
    inputs = [settings.init_from, str(Path(settings.init_from) / "dataset")] if settings.init_from else []
    _check_out(out, args, inputs)
    run = PPMORun(settings, out)
    if args.seeds or getattr(args, "ladder", None):
        return _many("ppmo", settings, run.out, args)
    ds = run.run(resume=args.resume, progress=not args.no_progress)
    r = ds.card.meta["results"][-1]
    print(one_line(f"{ds.name}: {r['distribution']} {r['n_learners']}x{r['n_episodes']} = {r['mean']:.1f} ± "
                   f"{r['std']:.1f} (meta-epoch {ds.card.meta['provenance']['selected_meta_epoch']} of {run.epoch}); "
                   f"dataset in {run.out / 'dataset'}"))
    _say_unspent_budget(run, settings.meta_epochs, "--meta-epochs")
    return 0


def _check_out(out: Path, args: argparse.Namespace, inputs: list[str]) -> None:
    """The run folder(s), checked before anything starts: one for a run, one per seed or rung for several."""
    from distillhub.distill import multirun

    ladder = getattr(args, "ladder", None)
    if ladder:
        folders = [out.with_name(f"{out.name}-l{level}") for level in multirun.parse_levels(ladder)]
    elif args.seeds:
        folders = [multirun.seed_folder(out, s) for s in multirun.parse_seeds(args.seeds)]
    else:
        folders = [out]
    for folder in folders:
        check_output_folder(folder, inputs=inputs, writes=RUN_FILES)


def _say_unspent_budget(run, cap: int, flag: str) -> None:
    """A run given --time-budget-s that stopped at its epoch count first: say so, and how to go on."""
    budget = run.s.time_budget_s
    if budget and run.epoch >= cap and run.elapsed < budget:
        print(f"note: stopped at {flag} {cap} with {run.elapsed:.0f} s of the {budget:.0f} s --time-budget-s used; "
              f"to train for the rest, run the same command with --resume and a larger {flag} (say {flag} 1000000)",
              file=sys.stderr)


def run_rl(args: argparse.Namespace) -> int:
    from distillhub.distill.ppmo import task_of
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPOSettings, check_run, settings_from_args

    settings = settings_from_args(PPOSettings, args, family=args.family)
    _check_many(args)
    task = task_of(settings)
    check_run(settings, task)
    out = Path(args.out) if args.out else Path("runs") / f"ppo-{task.name}"
    _check_out(out, args, [])
    run = PPORun(settings, out)
    if args.seeds:
        return _many("ppo", settings, run.out, args)
    res = run.run(resume=args.resume, progress=not args.no_progress)
    where = run.task.label
    print(one_line(f"PPO {where} after {run.epoch} epochs: {res['mean']:.1f} ± {res['std']:.1f} "
                   f"({res['n_learners']} x {res['n_episodes']} episodes, sampled actions); run folder {run.out}"))
    _say_unspent_budget(run, settings.epochs, "--epochs")
    return 0


def _check_many(args: argparse.Namespace) -> None:
    from distillhub.distill import multirun
    from distillhub.errors import DistillhubError
    from distillhub.executors import check_ray_address

    check_ray_address(args.ray_address)
    ladder = getattr(args, "ladder", None)
    if ladder and args.seeds:
        raise DistillhubError("--ladder and --seeds are one or the other: run a ladder per seed with --seed")
    if ladder:
        multirun.parse_levels(ladder)
    elif args.seeds:
        multirun.parse_seeds(args.seeds)
    else:
        _one_run_here(args)


def _one_run_here(args: argparse.Namespace) -> None:
    from distillhub.errors import DistillhubError

    if args.executor or args.ray_address or args.workers:
        raise DistillhubError("--executor, --ray-address and --workers place several runs (--seeds 0..4, or --ladder "
                              "4..0 on Atari); one run trains here: drop them, or add --seeds")


def _many(algorithm: str, settings, base: Path, args: argparse.Namespace) -> int:
    """``--seeds`` or ``--ladder``: the runs as jobs of the executor, one line per run and one over them."""
    from distillhub.distill import multirun

    ladder = getattr(args, "ladder", None)
    from distillhub.limits import check_device

    gpus = 1.0 if check_device(settings.device).type == "cuda" else 0.0  # `auto` too, where it picks CUDA
    if ladder:
        jobs = multirun.ladder_jobs(settings, multirun.parse_levels(ladder), lambda lv: base.with_name(f"{base.name}-l{lv}"),
                                    num_gpus=gpus)
    else:
        jobs = multirun.seed_jobs(algorithm, settings, multirun.parse_seeds(args.seeds), base, num_gpus=gpus)
    multirun.check_folders(jobs, resume=args.resume)
    executor = executor_from(args)
    from distillhub.executors import LocalExecutor

    summaries = (executor or LocalExecutor()).run(jobs, desc=f"{len(jobs)} runs", unit="run", progress=not args.no_progress)
    for job, sm in zip(jobs, summaries, strict=True):
        r = sm["result"]
        print(one_line(f"{job.label}: {sm['name']} {r['distribution']} {r['n_learners']}x{r['n_episodes']} = "
                       f"{r['mean']:.1f} ± {r['std']:.1f} after {sm['epochs']} epochs ({sm['seconds']:.1f} s); "
                       f"run folder {sm['out']}"))
    if not ladder and len(summaries) > 1:
        agg = multirun.summarise_runs(summaries)
        print(f"over {agg['n_runs']} seeds: {agg['mean']:.1f} ± {agg['std']:.1f} (mean ± std of the runs' means)")
    return 0


DISTILL = Command(
    "distill", help="distil a dataset with PPMO",
    description="Distil a dataset with PPMO (the paper's Algorithm 1; Algorithm 2, encoder rollback, "
    "on Atari). Writes OUT/checkpoint.pt (every few minutes and on Ctrl-C; continue with --resume), "
    "OUT/curves.csv and .png, and the dataset artifact OUT/dataset with its card and final evaluation. "
    "`distillhub distill FAMILY --help` lists the settings and their defaults for that family.",
    build=_distill_args, run=run_distill,
)
RL = Command(
    "rl", help="train a PPO baseline directly on the environment",
    description="PPO trained directly on the environment (CleanRL-style defaults), with the same "
    "network the learners have, for comparison with distillation.",
    build=_rl_args, run=run_rl,
)
