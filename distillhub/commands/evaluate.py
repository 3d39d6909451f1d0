"""``distillhub eval`` and ``distillhub table``: score learners trained on datasets, tabulate experiments."""

from __future__ import annotations

import argparse
import sys

from distillhub.commands.base import (
    Command,
    Parser,
    add_executor_args,
    add_output_args,
    check_output_file,
    emit,
    executor_from,
    positive,
    seed,
)
from distillhub.errors import InvalidSpecError

# EvalOptions field -> the `eval` flag's dest that sets it (every field has one; tests hold it to that)
EVAL_FLAGS = {"n_learners": "agents", "n_episodes": "episodes", "seed": "seed", "device": "device",
              "max_envs": "max_envs", "max_steps": "max_steps", "obs_norm": "obs_norm", "warmup_steps": "warmup_steps",
              "env": "env", "precision": "precision", "pipeline": "pipeline", "protocol": "protocol",
              "random_agent": "random_agent"}


def _eval_args(e: Parser) -> None:
    from distillhub.learners.distributions import DISTRIBUTIONS

    e.epilog = f"distributions: {', '.join(DISTRIBUTIONS)}, or a learner spec such as 'mlp(L=3,h=128,act=relu)'"
    e.add_argument("datasets", nargs="+", metavar="DATASET")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--dist", default="lambda", help="comma-separated learner distributions (default: lambda)")
    g.add_argument("--arch-grid", metavar="GRID",
                   help="architecture grid, e.g. L=0..5,h=32..256 (L counts by one, h doubles) or h=32,48,64")
    e.add_argument("--act", help="activation of --arch-grid learners (tanh, relu, linear; default: tanh)")
    e.add_argument("--paper-rows", action="store_true",
                   help="--arch-grid rows as the paper's Table 5 labels them (row L has L+1 hidden layers)")
    e.add_argument("--agents", type=positive, default=100, help="learners per cell (default: 100)")
    e.add_argument("--episodes", type=positive, default=100, help="episodes per learner (default: 100)")
    e.add_argument("--seed", type=seed, default=0, help="seed of learner inits and episodes (default: 0)")
    e.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    e.add_argument("--random-agent", action="store_true", help="add the uniform random agent as a row per dataset")
    e.add_argument("--mirror", metavar="DIR", help="mirror folder for registered datasets not yet cached")
    e.add_argument("--max-steps", type=positive, help="truncate every episode after this many agent steps (Atari guard)")
    e.add_argument("--env", metavar="ENV_ID",
                   help="the environment to score in, e.g. Hopper-v4 or cartpole-2d (default: the dataset's own); "
                   "it must be the one the dataset was distilled on: another version (a Hopper-v5 dataset on "
                   "Hopper-v4) or another task is refused, since its learners only mean something there")
    e.add_argument("--obs-norm", choices=["auto", "dataset", "warmup", "fixed-point"], default="auto",
                   help="MuJoCo observation normalisation: the dataset's frozen obs_mean/obs_var, or estimated "
                   "(needed for the authors' files, which lack them) by a warm-up with a running normaliser, or by "
                   "fixed-point: from the warm-up, the trained learners play and the statistics of the states they "
                   "visit are folded in until they stop moving (at most 8 iterations; see the row's note)")
    e.add_argument("--warmup-steps", type=positive, metavar="N",
                   help="steps of the warm-up that --obs-norm warmup and fixed-point start from (default: 1000)")
    e.add_argument("--precision", choices=["float32", "bfloat16"], default="float32",
                   help="dtype the trained Atari learners play in (default: float32). bfloat16 plays about 1.5x "
                   "faster on a CPU with bfloat16 units (the CNN reads half the memory); the action probabilities "
                   "move by about 0.0004 in total variation, so scores agree within their noise. Training is "
                   "float32 either way")
    e.add_argument("--pipeline", choices=["dataset", "ale-vector", "gymnasium"], default="dataset",
                   help="Atari preprocessing to play on (default: the one the dataset's card records). The two "
                   "give the same frames except right after a reset; ale-vector steps the emulators in C++ "
                   "threads alongside the CNN, so it plays a gymnasium-made dataset (the authors') faster")
    e.add_argument("--max-envs", type=positive, default=20_000, metavar="N",
                   help="most episodes played at once; learners are trained and played in chunks of "
                   "max-envs / episodes (default: 20000); each chunk after the first has seeds of its own, so "
                   "--max-envs is part of a cell's settings, like --seed")
    e.add_argument("--protocol", choices=["v2", "v1"], default="v2",
                   help="evaluation protocol (docs/protocol.md#evaluation): v2 (default) cuts a cell's learners into "
                   "chunks of 25 with seeds of their own, so any number of workers gives the same numbers; v1 "
                   "reproduces results made before it bit for bit")
    e.add_argument("--calibrate-lr", nargs="?", const="default", metavar="GRID",
                   help="calibrate the inner lr per architecture (--dist cells): evaluate each cell with the "
                   "dataset's inner lr times each multiplier of GRID (default 1/16,1/4,1,4,16) on the same learners "
                   "and episodes, each architecture keeping its best; costs one evaluation per multiplier (5x)")
    add_executor_args(e, auto=True)
    add_output_args(e)


def eval_options(args: argparse.Namespace):
    """The :class:`~distillhub.evaluate.options.EvalOptions` that ``eval``'s flags say (:data:`EVAL_FLAGS`)."""
    from distillhub.errors import InvalidArgumentError
    from distillhub.evaluate.options import EvalOptions

    values = {name: getattr(args, dest) for name, dest in EVAL_FLAGS.items()}
    if values.get("warmup_steps") is None:  # not given: the options' own default
        values.pop("warmup_steps", None)
    try:
        return EvalOptions(**values)
    except InvalidArgumentError as exc:  # named as the flag the user typed (`max_steps` -> `--max-steps`)
        dest = EVAL_FLAGS.get(exc.argument or "", "")
        if not dest or not str(exc).startswith(f"{exc.argument} "):
            raise
        flag = "--" + dest.replace("_", "-")
        raise InvalidArgumentError(flag + str(exc)[len(exc.argument or ""):], argument=flag) from None


def _check_unused_flags(args: argparse.Namespace) -> None:
    """Refuse a flag that would be silently ignored, as --obs-norm is where it does not apply."""
    from pathlib import Path

    from distillhub.errors import InvalidArgumentError, path_kind

    if args.arch_grid is None:
        for given, flag in ((args.act is not None, "--act"), (args.paper_rows, "--paper-rows")):
            if given:
                raise InvalidArgumentError(f"{flag} applies to --arch-grid learners; without --arch-grid it would be "
                                           f"ignored: add --arch-grid L=...,h=..., or drop {flag} (a --dist spec "
                                           "names its activation: mlp(L=2,act=relu))", argument=flag)
    if args.warmup_steps is not None and args.obs_norm not in ("warmup", "fixed-point"):
        raise InvalidArgumentError("--warmup-steps sets the warm-up of --obs-norm warmup or fixed-point (MuJoCo); "
                                   "without either it would be ignored: add --obs-norm warmup, or drop --warmup-steps",
                                   argument="--warmup-steps")
    kind = path_kind(Path(args.mirror).expanduser()) if args.mirror is not None else "a folder"
    if kind != "a folder":
        what = "does not exist" if kind == "nothing" else f"is {kind}, not a folder"
        raise InvalidArgumentError(f"--mirror {args.mirror} {what}: name the mirror folder, or drop --mirror",
                                   argument="--mirror")


def run_eval(args: argparse.Namespace) -> int:
    from distillhub.evaluate.tables import evaluate_arch_grid, evaluate_table, grid_pivot, render_eval
    from distillhub.learners.distributions import get_distribution, parse_arch_grid, split_distributions
    from distillhub.learners.spec import LearnerSpec
    from distillhub.limits import check_device, check_name
    from distillhub.registry import load_dataset
    from distillhub.tasks import task_for_env

    _check_unused_flags(args)
    opts = eval_options(args)
    if args.env:
        opts = opts.replace(env=task_for_env(args.env))  # a bad --env fails before anything loads
    check_device(args.device)
    for d in args.datasets:  # `eval ""` would otherwise load the current folder
        if not d.strip():
            raise InvalidSpecError("DATASET is empty; name a dataset (cartpole-2d-k3), a folder or a .pt file")
        check_name(d, "DATASET")
    check_output_file(args.output, inputs=args.datasets)

    def load_all():
        datasets = [load_dataset(d, mirror=args.mirror) for d in args.datasets]
        for ds in datasets:  # refuse a foreign --env or an option the dataset cannot take before running anything
            opts.check(ds)
        # a registered name resolves to a cached folder: the table must not land on a dataset's files either
        check_output_file(args.output, inputs=[ds.path for ds in datasets if getattr(ds, "path", None)])
        return datasets

    progress = not args.no_progress
    executor = executor_from(args, auto=True)
    wide = None
    if args.arch_grid is not None and args.calibrate_lr is not None:
        raise InvalidSpecError("--calibrate-lr calibrates --dist cells; drop it or --arch-grid")
    if args.arch_grid is not None:  # `--arch-grid ""` is a malformed grid, not "no grid"
        if args.precision != "float32" or args.pipeline != "dataset":
            raise InvalidSpecError("--precision and --pipeline are for Atari datasets, whose learner is fixed "
                                   "(alpha_a); --arch-grid evaluates MLP learners: drop one of them")
        grid, base = parse_arch_grid(args.arch_grid), LearnerSpec(act=args.act or "tanh")
        datasets = load_all()
        import pandas as pd

        long = pd.concat([evaluate_arch_grid(ds, grid, opts, base=base, paper_rows=args.paper_rows, progress=progress,
                                             executor=executor)
                          for ds in datasets], ignore_index=True)
        if len(datasets) == 1:
            wide = grid_pivot(long)
    else:
        names = split_distributions(args.dist)  # at top-level commas: `mlp(L=3,h=128,act=relu),xe` is two
        if not names:
            raise InvalidSpecError("--dist is empty; name at least one distribution, e.g. --dist lambda")
        dists = [get_distribution(n) for n in names]  # fail on a bad name before loading or running anything
        if args.calibrate_lr is not None:
            from distillhub.fidelity.proxies import evaluate_calibrated, parse_lr_grid

            lr_grid = parse_lr_grid(args.calibrate_lr, flag="--calibrate-lr")  # a bad grid: one line, before loading
        datasets = load_all()
        if args.calibrate_lr is not None:
            long = evaluate_calibrated(datasets, dists, opts, grid=lr_grid, progress=progress, executor=executor)
        else:
            long = evaluate_table(datasets, dists, opts, progress=progress, executor=executor)
    long = with_normalised(long, {ds.name: ds.task.name for ds in datasets})
    emit(render_eval(long, wide, args.format) + normalised_text(long, args.format), args.output)
    return 0


def with_normalised(long, tasks: dict[str, str]):
    """``long`` with two more columns: ``normalised``, each row's mean as ``100 * (score - random) / (reference -
    random)`` by its task's reference scores (:mod:`distillhub.references`), and ``reference``, what it was
    normalised by, or why it has no value (a task without an RL reference gets none, never an invented one)."""
    import math

    from distillhub.references import normalise

    rows = [normalise(tasks.get(name, ""), None if math.isnan(mean) else float(mean))  # NaN: no learner could act
            for name, mean in zip(long["dataset"], long["mean"])]
    return long.assign(normalised=[n.value for n in rows], reference=[n.label for n in rows])


def normalised_text(long, fmt: str) -> str:
    """The terminal table's normalised scores, each with its reference (csv, json, md and latex carry the columns)."""
    if fmt != "table" or "normalised" not in long.columns:
        return ""
    import math

    from distillhub.references import FORMULA

    keep = [c for c in ("dataset", "distribution", "L", "h") if c in long.columns]
    shown = long[keep + ["normalised", "reference"]].copy()
    shown["normalised"] = [f"{v:.1f}" if v is not None and not math.isnan(v) else "—" for v in shown["normalised"]]
    width = max(len(r) for r in shown["reference"])
    text = shown.to_string(index=False, formatters={"reference": lambda r: r.ljust(width)})
    return f"\nnormalised = {FORMULA}:\n" + "\n".join(line.rstrip() for line in text.splitlines()) + "\n"


def _table_args(t: Parser) -> None:
    t.add_argument("experiment", metavar="EXPERIMENT", help="path of the definition, e.g. eval/table1.yaml")
    t.add_argument("--agents", type=positive, help="override the definition's learners per cell")
    t.add_argument("--episodes", type=positive, help="override the definition's episodes per learner")
    t.add_argument("--seed", type=seed, help="override the definition's seed")
    t.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    t.add_argument("--results-dir", metavar="DIR", help="where to write NAME.md/.csv/.json (default: eval/results)")
    t.add_argument("--plot-only", action="store_true",
                   help="only re-draw NAME.png (heatmap or grouped bars) from the saved NAME.csv; evaluates nothing")
    t.add_argument("--reuse", action="store_true",
                   help="comparison tables (eval/table4.yaml): copy each random-agent or dataset cell whose "
                   "definition, dataset (sha256), size and seed are those of a row of the saved NAME.json instead "
                   "of evaluating it again, so adding a cell costs that cell only; the .md says how many were copied")
    t.add_argument("--protocol", choices=["v2", "v1"], default="v2",
                   help="evaluation protocol (docs/protocol.md#evaluation): v2 (default) cuts a cell's learners into "
                   "chunks of 25 with seeds of their own, so any number of workers gives the same numbers; v1 "
                   "reproduces results made before it bit for bit")
    add_executor_args(t, "cells' chunks (and a fidelity study's ground truth)", auto=True)
    add_output_args(t)


def run_table(args: argparse.Namespace) -> int:
    from pathlib import Path

    from distillhub.evaluate.tables import render
    from distillhub.experiments import load_experiment, run_experiment, write_results
    from distillhub.limits import check_device

    check_output_file(args.output, inputs=[args.experiment])  # `--output eval/table1.yaml` would replace the definition
    exp = load_experiment(args.experiment)
    check_device(args.device)
    out_dir = Path(args.results_dir) if args.results_dir else exp.results_dir
    if args.plot_only:
        from distillhub.plots import table_plot_from_results

        png = table_plot_from_results(exp, out_dir)
        print(f"wrote {png}" if png else f"{exp.name}: a {exp.kind} table has no picture; its numbers read better")
        return 0
    long, wide = run_experiment(exp, n_learners=args.agents, n_episodes=args.episodes, seed=args.seed,
                                device=args.device, progress=not args.no_progress, executor=executor_from(args, auto=True),
                                reuse=out_dir / f"{exp.name}.json" if args.reuse else None, protocol=args.protocol)
    paths = write_results(exp, long, wide, out_dir)
    emit((exp.title + "\n" if args.format == "table" else "") + render(long, wide, args.format), args.output)
    picture = " and .png" if any(p.suffix == ".png" for p in paths) else ""
    print(f"wrote {out_dir / exp.name}.md, .csv and .json{picture}", file=sys.stderr)
    return 0


EVAL = Command(
    "eval", help="train sampled learners one step on datasets and score them",
    description="Sample learners from a distribution (or an architecture grid), train each one SGD step on "
    "the dataset, run episodes with sampled actions, and report mean and std across learners, IQM and a 95% "
    "bootstrap CI of the mean. DATASET is a bundled name (cartpole-2d-k3), an artifact folder, or an "
    "authors' .pt file.",
    build=_eval_args, run=run_eval,
)
TABLE = Command(
    "table", help="run an experiment definition from eval/ and write its table",
    description="Run an experiment definition (eval/table1.yaml, eval/table5.yaml, "
    "eval/random_agent.yaml) and write its table next to it (eval/results/NAME.md and .csv) or to --output.",
    build=_table_args, run=run_table,
)
