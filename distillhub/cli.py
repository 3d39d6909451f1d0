"""The ``distillhub`` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from distillhub.errors import DistillhubError, InvalidSpecError, one_line

EPILOG = """examples:
  distillhub eval cartpole-2d-k3 --dist lambda,xe,random-h
  distillhub eval cartpole-2d-k3 --arch-grid L=0..5,h=32..256 --agents 20 --episodes 10
  distillhub import distiller_sd_2dcp_b3.pt -o datasets/rl2sl-cartpole-2d-k3
  distillhub table eval/table1.yaml
  distillhub distill cartpole --dims 2 --k 3 --time-budget-s 1500 --out runs/cp2d
  distillhub distill atari --game pong --k 4 --encoder-level 4
  distillhub distill mujoco --env Reacher-v4 --k 64 --time-budget-s 2700
  distillhub rl cartpole --dims 2
  distillhub rl mujoco --env Reacher-v4
  distillhub fidelity cartpole-2d-k3 --space mlp --n-archs 200 --ppo-steps 100000 --seeds 3 --jobs 2

Set DISTILLHUB_DEBUG=1 to see full tracebacks."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``distillhub eval: error: ... (see --help)``, exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _positive(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if not 0 <= v < 2**64:
        raise argparse.ArgumentTypeError(f"expected an integer in [0, 2**64), got {v}")
    return v


def _size(text: str) -> int:
    from distillhub.limits import parse_size

    try:
        return parse_size(text, what="--memory-limit")
    except DistillhubError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    from distillhub.distill.settings import PPMOSettings, PPOSettings, add_settings_arguments
    from distillhub.evaluate.tables import FORMATS
    from distillhub.learners.distributions import DISTRIBUTIONS

    p = _Parser(
        prog="distillhub",
        description="Distilled reinforcement-learning datasets: evaluate, distil, import and tabulate.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from distillhub import __version__

    p.add_argument("--version", action="version", version=f"distillhub {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def output_args(q: argparse.ArgumentParser) -> None:
        q.add_argument("--format", choices=FORMATS, default="table", help="output format (default: table)")
        q.add_argument("--output", "-O", metavar="FILE", help="also write the output to FILE (format from --format)")
        q.add_argument("--no-progress", action="store_true", help="hide the progress bar")
        memory_arg(q)

    def memory_arg(q: argparse.ArgumentParser) -> None:
        q.add_argument("--memory-limit", type=_size, metavar="SIZE",
                       help="refuse work estimated to need more memory than SIZE, e.g. 8G or 512MiB (default: "
                       "DISTILLHUB_MEMORY_LIMIT, or half of this machine's memory)")

    e = sub.add_parser(
        "eval", help="train sampled learners one step on datasets and score them",
        description="Sample learners from a distribution (or an architecture grid), train each one SGD step on "
        "the dataset, run episodes with sampled actions, and report mean and std across learners, IQM and a 95%% "
        "bootstrap CI of the mean. DATASET is a bundled name (cartpole-2d-k3), an artifact folder, or an "
        "authors' .pt file.",
        epilog=f"distributions: {', '.join(DISTRIBUTIONS)}, or a learner spec such as 'mlp(L=3,h=128,act=relu)'",
    )
    e.add_argument("datasets", nargs="+", metavar="DATASET")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--dist", default="lambda", help="comma-separated learner distributions (default: lambda)")
    g.add_argument("--arch-grid", metavar="GRID",
                   help="architecture grid, e.g. L=0..5,h=32..256 (L counts by one, h doubles) or h=32,48,64")
    e.add_argument("--act", default="tanh", help="activation of --arch-grid learners (tanh, relu, linear)")
    e.add_argument("--paper-rows", action="store_true",
                   help="--arch-grid rows as the paper's Table 5 labels them (row L has L+1 hidden layers)")
    e.add_argument("--agents", type=_positive, default=100, help="learners per cell (default: 100)")
    e.add_argument("--episodes", type=_positive, default=100, help="episodes per learner (default: 100)")
    e.add_argument("--seed", type=_seed, default=0, help="seed of learner inits and episodes (default: 0)")
    e.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    e.add_argument("--random-agent", action="store_true", help="add the uniform random agent as a row per dataset")
    e.add_argument("--mirror", metavar="DIR", help="mirror folder for registered datasets not yet cached")
    e.add_argument("--max-steps", type=_positive, help="truncate every episode after this many agent steps (Atari guard)")
    e.add_argument("--env", metavar="ENV_ID",
                   help="the environment to score in, e.g. Hopper-v4 or cartpole-2d (default: the dataset's own); "
                   "it must be the one the dataset was distilled on: another version (a Hopper-v5 dataset on "
                   "Hopper-v4) or another task is refused, since its learners only mean something there")
    e.add_argument("--obs-norm", choices=["auto", "dataset", "warmup", "fixed-point"], default="auto",
                   help="MuJoCo observation normalisation: the dataset's frozen obs_mean/obs_var, or estimated "
                   "(needed for the authors' files, which lack them) by a warm-up with a running normaliser, or by "
                   "fixed-point: from the warm-up, the trained learners play and the statistics of the states they "
                   "visit are folded in until they stop moving (at most 8 iterations; see the row's note)")
    e.add_argument("--precision", choices=["float32", "bfloat16"], default="float32",
                   help="dtype the trained Atari learners play in (default: float32). bfloat16 plays about 1.5x "
                   "faster on a CPU with bfloat16 units (the CNN reads half the memory); the action probabilities "
                   "move by about 0.0004 in total variation, so scores agree within their noise. Training is "
                   "float32 either way")
    e.add_argument("--pipeline", choices=["dataset", "ale-vector", "gymnasium"], default="dataset",
                   help="Atari preprocessing to play on (default: the one the dataset's card records). The two "
                   "give the same frames except right after a reset; ale-vector steps the emulators in C++ "
                   "threads alongside the CNN, so it plays a gymnasium-made dataset (the authors') faster")
    output_args(e)

    t = sub.add_parser("table", help="run an experiment definition from eval/ and write its table",
                       description="Run an experiment definition (eval/table1.yaml, eval/table5.yaml, "
                       "eval/random_agent.yaml) and write its table next to it (eval/results/NAME.md and .csv) "
                       "or to --output.")
    t.add_argument("experiment", metavar="EXPERIMENT", help="path of the definition, e.g. eval/table1.yaml")
    t.add_argument("--agents", type=_positive, help="override the definition's learners per cell")
    t.add_argument("--episodes", type=_positive, help="override the definition's episodes per learner")
    t.add_argument("--seed", type=_seed, help="override the definition's seed")
    t.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    t.add_argument("--results-dir", metavar="DIR", help="where to write NAME.md/.csv/.json (default: eval/results)")
    t.add_argument("--plot-only", action="store_true",
                   help="only re-draw NAME.png (heatmap or grouped bars) from the saved NAME.csv; evaluates nothing")
    output_args(t)

    i = sub.add_parser("import", help="convert an authors' published .pt file into a distillhub dataset folder",
                       description="Convert an authors' legacy file (N-D cart-pole or Atari torch.save dict of x, y, inner_lr, "
                       "with --encoder for Atari encoder levels; MuJoCo *_b64_state.ckpt) into an "
                       "artifact folder (dataset.safetensors + README.md card with its provenance). The file is read "
                       "with weights_only=True: nothing in it is executed.")
    i.add_argument("path", metavar="PATH")
    i.add_argument("-o", "--out", metavar="OUT", help="output folder (default: ./<name>)")
    i.add_argument("--task", help="task, e.g. cartpole-3d (default: inferred from the tensor shapes)")
    i.add_argument("--k", type=_positive, help="expected number of instances (checked against the file)")
    i.add_argument("--name", help="dataset name in the card")
    i.add_argument("--source-url", help="upstream URL to record (known published files are recognised by sha256)")
    i.add_argument("--encoder", metavar="ENCODER_PT", help="Atari: the authors' encoder_sd.pt that goes with PATH")
    i.add_argument("--force", action="store_true",
                   help="replace the distillhub dataset already in OUT (its README.md must be a distillhub card; "
                   "other files there are left alone). Without it OUT must be new or empty")
    memory_arg(i)

    d = sub.add_parser("distill", help="distil a dataset with PPMO",
                       description="Distil a dataset with PPMO (the paper's Algorithm 1; Algorithm 2, encoder rollback, "
                       "on Atari). Writes OUT/checkpoint.pt (every few minutes and on Ctrl-C; continue with --resume), "
                       "OUT/curves.csv and .png, and the dataset artifact OUT/dataset with its card and final evaluation. "
                       "`distillhub distill FAMILY --help` lists the settings and their defaults for that family.")
    dfam = d.add_subparsers(dest="family", required=True, metavar="FAMILY", parser_class=_Parser)
    family_help = {
        "cartpole": ("N-D cart-pole", "distillhub distill cartpole --dims 2 --k 3 --time-budget-s 1500"),
        "atari": ("an ALE game with the paper's preprocessing (alpha_a learners, optional encoder)",
                  "distillhub distill atari --game pong --k 4 --encoder-level 4"),
        "mujoco": ("a gymnasium MuJoCo environment (Gaussian learners, running observation normalisation "
                   "frozen into the dataset)", "distillhub distill mujoco --env Reacher-v4 --k 64 --time-budget-s 2700"),
    }
    def add_family_parsers(families, cls, *, help_fmt: str, desc_fmt: str, out_default: str) -> None:
        for fam, (what, example) in family_help.items():
            f = families.add_parser(fam, help=help_fmt.format(what=what),
                                    description=desc_fmt.format(what=what, example=example))
            f.add_argument("--out", help=f"run folder (default: {out_default})")
            f.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
            f.add_argument("--no-progress", action="store_true", help="hide the progress bar")
            add_settings_arguments(f, cls, family=fam)

    add_family_parsers(dfam, PPMOSettings, help_fmt="distil {what}", desc_fmt="PPMO on {what}. Example: {example}",
                       out_default="runs/<dataset name>")

    r = sub.add_parser("rl", help="train a PPO baseline directly on the environment",
                       description="PPO trained directly on the environment (CleanRL-style defaults), with the same "
                       "network the learners have, for comparison with distillation.")
    rfam = r.add_subparsers(dest="family", required=True, metavar="FAMILY", parser_class=_Parser)
    add_family_parsers(rfam, PPOSettings, help_fmt="PPO on {what}", desc_fmt="PPO on {what}.",
                       out_default="runs/ppo-<task>")

    ls = sub.add_parser("list", help="list the registered datasets",
                        description="List the datasets of the registry index (cards/): ours (distillhub/...) and the "
                        "paper authors' (rl2sl/...), with task, k, encoder level, source, whether cached, and the "
                        "lambda score recorded in the card.")
    ls.add_argument("--task", help="only this task, e.g. cartpole-3d or centipede")
    ls.add_argument("--k", type=_positive, help="only datasets with k instances")
    ls.add_argument("--namespace", choices=["distillhub", "rl2sl"], help="only this namespace")
    ls.add_argument("--tag", help="only datasets carrying this tag (e.g. atari, mujoco, paper)")
    ls.add_argument("--json", action="store_true", help="print JSON")

    se = sub.add_parser("search", help="search the registry by text",
                        description="Find registered datasets whose name, task, description or tags contain TEXT.")
    se.add_argument("text", metavar="TEXT")
    se.add_argument("--json", action="store_true", help="print JSON")

    sh = sub.add_parser("show", help="show a dataset's card",
                        description="Print a registered dataset's card: metadata (task, k, learner, provenance, "
                        "source and sha256) and its Markdown body.")
    sh.add_argument("name", metavar="NAME", help="e.g. centipede-k10 or rl2sl/cartpole-3d-k4")
    sh.add_argument("--json", action="store_true", help="print the card's metadata as JSON")
    sh.add_argument("--plot", action="store_true",
                    help="draw the instances and their labels to a PNG instead of printing the card (NAME may also "
                    "be a dataset folder; a registered name is pulled first)")
    sh.add_argument("-o", "--output", metavar="FILE.png", help="with --plot: the PNG to write (default: ./NAME.png)")

    cu = sub.add_parser("curves", help="overlay the learning curves of runs",
                        description="Overlay the training return and evaluation score of several runs (their "
                        "curves.csv) against (meta-)epoch and wall time, to compare seeds or ladder levels.")
    cu.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders (distillhub distill/rl --out)")
    cu.add_argument("-o", "--output", metavar="FILE.png", default="curves.png", help="the PNG to write (default: curves.png)")
    cu.add_argument("--title", help="figure title (default: the runs' names)")

    pl = sub.add_parser("pull", help="download, verify, convert and cache datasets",
                        description="Resolve NAME (ours first, then the paper's; NAME@version pins), download the "
                        "bytes (or take them from --mirror), verify their sha256, convert legacy files safely, and "
                        "store the artifact atomically in the cache (DISTILLHUB_CACHE). A cached pinned name makes no "
                        "network request. Also takes hf://org/repo@revision.")
    pl.add_argument("names", nargs="+", metavar="NAME")
    pl.add_argument("--mirror", metavar="DIR", help="local folder mirroring upstream URLs (or DISTILLHUB_MIRROR)")
    pl.add_argument("--force", action="store_true", help="download again even if cached")
    pl.add_argument("--no-progress", action="store_true", help="hide the progress bar")

    ve = sub.add_parser("verify", help="re-hash cached datasets",
                        description="Re-hash the cached copies (all, or those named) against their cards' sha256. "
                        "Exit code 1 if any differs.")
    ve.add_argument("names", nargs="*", metavar="NAME")

    rm = sub.add_parser("rm", help="remove a dataset from the cache",
                        description="Delete the cached revisions of NAME (or only NAME@revision).")
    rm.add_argument("name", metavar="NAME")

    fi = sub.add_parser(
        "fidelity", help="does the one-step score rank architectures as RL training does?",
        description="Sample architectures from a search space, score each by the dataset's one-step score and by "
        "baselines (parameter count, FLOPs, synflow, a random dataset of the same shape), train each by PPO on the "
        "real environment for a fixed budget with several seeds (batched; cached in DISTILLHUB_CACHE/groundtruth, "
        "shared by every dataset of the task), and report Spearman, Kendall tau-b, Spearman within the top 5/10/20, "
        "top-1 %% of best and regret@1 with 95%% bootstrap intervals, beside the ground truth's noise ceiling. "
        "Writes OUT/fidelity.md, .csv, .json, -archs.csv and .png.",
        epilog="example: distillhub fidelity cartpole-2d-k3 --space mlp --n-archs 200 --ppo-steps 100000 --seeds 3 "
        "--jobs 2")
    fi.add_argument("dataset", metavar="DATASET", help="a bundled name (cartpole-2d-k3), an artifact folder or .pt file")
    fi.add_argument("--out", metavar="DIR", help="where to write the results (default: runs/fidelity-<dataset>)")
    fi.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    import dataclasses

    from distillhub.fidelity.ppo import PPO_FIELDS
    from distillhub.fidelity.study import FidelitySettings

    add_settings_arguments(fi, FidelitySettings)
    add_settings_arguments(fi.add_argument_group("ground-truth PPO (defaults: distillhub rl cartpole's)"), PPOSettings,
                           skip=tuple(f.name for f in dataclasses.fields(PPOSettings) if f.name not in PPO_FIELDS))

    pu = sub.add_parser("push", help="publish a dataset folder to a Hugging Face dataset repo",
                        description="Upload an artifact folder (dataset.safetensors + README.md card) to a Hugging "
                        "Face dataset repo, creating it if needed, and print the pinned revision to pull it by. "
                        "HF_ENDPOINT selects the server, HF_TOKEN (or --token) authenticates.")
    pu.add_argument("path", metavar="PATH", help="artifact folder, e.g. distillhub/data/cartpole-2d-k3")
    pu.add_argument("--to", required=True, metavar="hf://ORG/REPO")
    pu.add_argument("--token", help="Hugging Face token (default: HF_TOKEN or the saved login)")
    pu.add_argument("--message", help="commit message")
    return p


def _check_output(path: str | None) -> None:
    """Refuse an ``--output`` that cannot be written before any work is done: a folder, a file whose
    folder is a file, a name too long, a folder that is not writable."""
    if not path:
        return
    from distillhub.errors import OutputPathError
    from distillhub.limits import check_name

    check_name(path, "--output")
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"--output {path} is a folder; name a file in it, e.g. {p / 'results.txt'}", path=path)
    parent = next((q for q in p.absolute().parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OutputPathError(f"cannot write --output {path}: {parent} is a file, not a folder", path=path)
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write --output {path}: {parent} is not writable", path=path)


def _emit(text: str, args: argparse.Namespace) -> None:
    if getattr(args, "output", None):  # the file first: a failed write must not look like success
        from distillhub.errors import OutputPathError

        out = Path(args.output)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text)
        except OSError as exc:
            raise OutputPathError(f"cannot write --output {out}: {exc.strerror or exc.__class__.__name__}",
                                  path=str(out)) from None
    sys.stdout.write(text)


def cmd_eval(args: argparse.Namespace) -> int:
    from distillhub.envs.tasks import task_for_env
    from distillhub.evaluate.core import play_dtype, play_task, scoring_task
    from distillhub.evaluate.obsnorm import check_obs_norm
    from distillhub.evaluate.tables import brief, evaluate_arch_grid, evaluate_table, render
    from distillhub.learners.distributions import get_distribution, parse_arch_grid
    from distillhub.learners.spec import LearnerSpec
    from distillhub.limits import check_device, check_name
    from distillhub.registry import load_dataset

    progress = not args.no_progress
    env = task_for_env(args.env) if args.env else None  # a bad --env fails before anything loads
    check_device(args.device)
    _check_output(args.output)
    for d in args.datasets:  # `eval ""` would otherwise load the current folder
        if not d.strip():
            raise InvalidSpecError("DATASET is empty; name a dataset (cartpole-2d-k3), a folder or a .pt file")
        check_name(d, "DATASET")

    def load_all():
        datasets = [load_dataset(d, mirror=args.mirror) for d in args.datasets]
        for ds in datasets:  # refuse a foreign --env or an option the dataset cannot take before running anything
            scoring_task(ds, env)
            play_dtype(args.precision, ds)
            play_task(ds, args.pipeline)
            check_obs_norm(args.obs_norm, ds)
        return datasets

    if args.arch_grid is not None:  # `--arch-grid ""` is a malformed grid, not "no grid"
        if args.precision != "float32" or args.pipeline != "dataset":
            raise InvalidSpecError("--precision and --pipeline are for Atari datasets, whose learner is fixed "
                                   "(alpha_a); --arch-grid evaluates MLP learners: drop one of them")
        grid = parse_arch_grid(args.arch_grid)
        base = LearnerSpec(act=args.act)
        datasets = load_all()
        frames = [evaluate_arch_grid(ds, grid, base=base, paper_rows=args.paper_rows, n_learners=args.agents,
                                     n_episodes=args.episodes, seed=args.seed, device=args.device, progress=progress)
                  for ds in datasets]
        import pandas as pd

        long = pd.concat(frames, ignore_index=True)
        wide = None
        if len(datasets) == 1:
            wide = long.pivot(index="L", columns="h", values="mean").round(1)
            wide.columns = [f"h={c}" for c in wide.columns]
            wide.index = [f"L={i}" for i in wide.index]
    else:
        names = [n.strip() for n in args.dist.split(",") if n.strip()]
        if not names:
            raise InvalidSpecError("--dist is empty; name at least one distribution, e.g. --dist lambda")
        dists = [get_distribution(n) for n in names]  # fail on a bad name before loading or running anything
        datasets = load_all()
        long = evaluate_table(datasets, dists, n_learners=args.agents, n_episodes=args.episodes, seed=args.seed,
                              device=args.device, random_agent=args.random_agent, progress=progress,
                              max_steps=args.max_steps, obs_norm=args.obs_norm, precision=args.precision,
                              pipeline=args.pipeline)
        wide = None
    if args.format == "table":
        text = brief(long).to_string(index=False) + "\n"
        if wide is not None:
            text = wide.to_string() + "\n\n" + text
        notes = sorted({n for n in long.get("note", []) if n})
        text += "".join(f"note: {n}\n" for n in notes)
    else:
        text = render(long, wide if args.format in ("md", "latex") else None, args.format)
    _emit(text, args)
    return 0


def cmd_table(args: argparse.Namespace) -> int:
    from distillhub.evaluate.tables import load_experiment, render, run_experiment
    from distillhub.limits import check_device
    from distillhub.plots import table_plot_from_results, write_table_plot

    exp = load_experiment(args.experiment)
    check_device(args.device)
    _check_output(args.output)
    out_dir = Path(args.results_dir) if args.results_dir else exp.path.parent / "results"
    if args.plot_only:
        png = table_plot_from_results(exp, out_dir)
        print(f"wrote {png}" if png else f"{exp.name}: a {exp.kind} table has no picture; its numbers read better")
        return 0
    long, wide = run_experiment(exp, n_learners=args.agents, n_episodes=args.episodes, seed=args.seed,
                                device=args.device, progress=not args.no_progress)
    out_dir.mkdir(parents=True, exist_ok=True)
    header = f"# {exp.title}\n\n" + "".join(f"- {n}\n" for n in exp.notes)
    sizes = long[["n_learners", "n_episodes", "seed"]].dropna().drop_duplicates()
    if len(sizes) == 1:
        n, m, seed = (int(v) for v in sizes.iloc[0])
        header += f"- {n} learners x {m} episodes per cell, seed {seed}, {long['seconds'].sum():.1f} s\n\n"
    else:
        header += "- cell sizes and seeds vary: see the n_learners, n_episodes and seed columns of the CSV/JSON\n\n"
    (out_dir / f"{exp.name}.md").write_text(header + render(long, wide, "md") + "\n")
    (out_dir / f"{exp.name}.csv").write_text(render(long, wide, "csv"))
    (out_dir / f"{exp.name}.json").write_text(render(long, wide, "json"))
    if "archs" in long.attrs:  # a fidelity study: every architecture's scores beside the metrics
        (out_dir / f"{exp.name}-archs.csv").write_text(long.attrs["archs"].to_csv(index=False))
    png = write_table_plot(exp, long, out_dir)
    _emit((exp.title + "\n" if args.format == "table" else "") + render(long, wide, args.format), args)
    print(f"wrote {out_dir / exp.name}.md, .csv and .json" + (" and .png" if png else ""), file=sys.stderr)
    return 0


def cmd_fidelity(args: argparse.Namespace) -> int:
    from distillhub.distill.settings import settings_from_args
    from distillhub.fidelity.ppo import PPOConfig
    from distillhub.fidelity.study import FidelitySettings, run_fidelity

    settings, ppo = settings_from_args(FidelitySettings, args), settings_from_args(PPOConfig, args)
    result = run_fidelity(args.dataset, settings, ppo=ppo, progress=not args.no_progress)
    out = Path(args.out) if args.out else Path("runs") / f"fidelity-{result.dataset.replace('/', '-')}"
    paths = result.write(out)
    print(result.summary() + "\n\n" + result.table().to_string())
    print(f"wrote {', '.join(p.name for p in paths)} in {out}", file=sys.stderr)
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    from distillhub.limits import check_name
    from distillhub.registry.legacy import import_legacy, save_imported

    for value, what in ((args.name, "--name"), (args.out, "-o/--out")):
        if value is not None:
            check_name(value, what)
    ds = import_legacy(args.path, task=args.task, k=args.k, name=args.name, source_url=args.source_url,
                       encoder=args.encoder)
    out = Path(args.out) if args.out else Path(ds.name.replace("/", "-"))
    save_imported(ds, out, force=args.force)
    print(f"imported {args.path} -> {out} ({ds.name}: {ds.task.name}, k = {ds.k}, inner lr {float(ds.inner_lr):.4g})")
    return 0


def cmd_distill(args: argparse.Namespace) -> int:
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings, settings_from_args

    settings = settings_from_args(PPMOSettings, args, family=args.family)
    run = PPMORun(settings, args.out or "runs/placeholder")
    if not args.out:
        run.out = Path("runs") / run.name
    ds = run.run(resume=args.resume, progress=not args.no_progress)
    r = ds.card.meta["results"][-1]
    print(f"{ds.name}: {r['distribution']} {r['n_learners']}x{r['n_episodes']} = {r['mean']:.1f} ± {r['std']:.1f} "
          f"(meta-epoch {ds.card.meta['provenance']['selected_meta_epoch']} of {run.epoch}); dataset in {run.out / 'dataset'}")
    return 0


def cmd_rl(args: argparse.Namespace) -> int:
    from distillhub.distill.ppo import PPORun
    from distillhub.distill.settings import PPOSettings, settings_from_args

    settings = settings_from_args(PPOSettings, args, family=args.family)
    run = PPORun(settings, "runs/placeholder")
    run.out = Path(args.out) if args.out else Path("runs") / f"ppo-{run.task.name}"
    res = run.run(resume=args.resume, progress=not args.no_progress)
    where = run.task.name if run.task.family == "cartpole" else run.task.env_id
    print(f"PPO {where} after {run.epoch} epochs: {res['mean']:.1f} ± {res['std']:.1f} "
          f"({res['n_learners']} x {res['n_episodes']} episodes, sampled actions); run folder {run.out}")
    return 0


def _print_frame(df, as_json: bool, empty: str) -> None:
    if as_json:
        import json

        print(json.dumps(json.loads(df.to_json(orient="records")), indent=2))
    else:
        print(df.to_string(index=False) if len(df) else empty)


def cmd_list(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import list_datasets

    df = list_datasets(task=args.task, k=args.k, namespace=args.namespace, tag=args.tag)
    _print_frame(df.drop(columns=["tags"]) if not args.json else df, args.json, "no dataset matches")
    return 0


def cmd_search(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import search

    df = search(args.text)
    _print_frame(df, args.json, f"no dataset matches `{args.text}`")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    import json

    import yaml

    from distillhub.registry.ops import show

    if args.plot or args.output:
        from distillhub.plots import write_dataset_plot

        if not args.plot:
            raise InvalidSpecError("-o/--output names the --plot picture: add --plot")
        path, (w, h), ds = write_dataset_plot(args.name, args.output)
        print(f"wrote {path} ({w} x {h} px): {ds.name}, sha256 {ds.card.meta.get('sha256', '')[:16]}…")
        return 0
    info = show(args.name)
    if args.json:
        print(json.dumps({**info["meta"], "cached_path": info["cached_path"]}, indent=2, default=str))
        return 0
    m = info["meta"]
    src = m["source"]
    print(f"{m['name']}  (version {m['version']}, {m['license']})")
    print(f"task: {m['task']['env_id']} {m['task'].get('env_kwargs') or ''}  obs {m['task']['observation_shape']}  "
          f"actions {m['task']['action_space']}")
    print(f"k = {m['k']} (k_min {m['k_min']}), encoder level {m['encoder'].get('level', 0)}, "
          f"inner lr {m['inner_optimizer']['lr']:.4g}, learner {m['learner'].get('distribution')}")
    print(f"source: {src['kind']}  sha256 {m['sha256']}")
    for f in src.get("files") or []:
        print(f"  {f['role']}: {f['url']}\n    sha256 {f['sha256']}")
    print(f"cached: {info['cached_path'] or 'no (distillhub pull ' + m['name'] + ')'}")
    print("provenance:\n  " + yaml.safe_dump(m["provenance"], sort_keys=False, width=100).replace("\n", "\n  ").rstrip())
    print()
    print(info["body"].rstrip())
    return 0


def cmd_curves(args: argparse.Namespace) -> int:
    from distillhub.plots import curves_figure, figure_pixels, save_figure

    fig = curves_figure(args.runs, title=args.title)
    w, h = figure_pixels(fig)
    print(f"wrote {save_figure(fig, args.output)} ({w} x {h} px, {len(args.runs)} run(s))")
    return 0


def cmd_pull(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import pull

    for name in args.names:
        ds = pull(name, mirror=args.mirror, progress=not args.no_progress, force=args.force)
        print(f"{name}: {ds.name} ({ds.task.name}, k = {ds.k}) in {ds.path}  sha256 {ds.card.meta.get('sha256', '')[:16]}…")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import verify

    df = verify(args.names or None)
    for p in df.attrs.get("stale_staging", []):
        print(f"removed stale staging {p} (left by an interrupted pull)")
    if not len(df):
        print("nothing cached")
        return 0
    for r in df.itertuples():
        status = "ok" if r.ok else f"BROKEN: {r.actual}" if r.expected is None else \
            f"MISMATCH: expected {r.expected}, got {r.actual}"
        print(f"{r.name}@{r.revision}: {status}")
    return 0 if bool(df["ok"].all()) else 1


def cmd_rm(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import remove

    for p in remove(args.name):
        print(f"removed {p}")
    return 0


def cmd_push(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import push

    repo, rev = push(args.path, args.to, token=args.token, message=args.message)
    print(f"pushed {args.path} to hf://{repo} at revision {rev}")
    print(f"pull it with: distillhub pull hf://{repo}@{rev}")
    return 0


COMMANDS = {"eval": cmd_eval, "table": cmd_table, "import": cmd_import, "distill": cmd_distill, "rl": cmd_rl,
            "list": cmd_list, "search": cmd_search, "show": cmd_show, "pull": cmd_pull, "verify": cmd_verify,
            "rm": cmd_rm, "push": cmd_push, "curves": cmd_curves, "fidelity": cmd_fidelity}


def _os_error(exc: OSError) -> str:
    """One line for an error the operating system raised: what it said, about which path, and where
    distillhub's own paths come from."""
    what = exc.strerror or (str(exc).splitlines() or [exc.__class__.__name__])[0]
    paths = " -> ".join(str(p) for p in (exc.filename, exc.filename2) if p is not None)
    hint = " (the dataset cache is DISTILLHUB_CACHE; outputs go where -o/--output/--out say)"
    return f"{paths}: {what}{hint}" if paths else f"{what}{hint}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from distillhub.limits import memory_limit_of

    try:
        with memory_limit_of(getattr(args, "memory_limit", None)):
            return COMMANDS[args.command](args)
    except DistillhubError as exc:
        if os.environ.get("DISTILLHUB_DEBUG"):
            raise
        print(f"distillhub {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the machine refused (a read-only or full disk, a file where a folder should be)
        if os.environ.get("DISTILLHUB_DEBUG"):
            raise
        print(f"distillhub {args.command}: error: {one_line(_os_error(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"distillhub {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
