"""The registry commands: ``list``, ``search``, ``show``, ``pull``, ``verify``, ``rm`` and ``push``.

They import neither torch nor scipy until a dataset is loaded, so that they answer at once.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING

from distillhub.commands.base import Command, Parser, add_memory_arg, positive
from distillhub.errors import InvalidSpecError
from distillhub.registry.index import NAMESPACES

if TYPE_CHECKING:
    from distillhub.dataset import Dataset


def _print_frame(df, as_json: bool, empty: str) -> None:
    if as_json:
        import json

        print(json.dumps(json.loads(df.to_json(orient="records")), indent=2))
    else:
        print(df.to_string(index=False) if len(df) else empty)


def _list_args(ls: Parser) -> None:
    ls.add_argument("--task", help="only this task, e.g. cartpole-3d or centipede")
    ls.add_argument("--k", type=positive, help="only datasets with k instances")
    ls.add_argument("--namespace", choices=NAMESPACES, help="only this namespace")
    ls.add_argument("--tag", help="only datasets carrying this tag (e.g. atari, mujoco, paper)")
    ls.add_argument("--min-fidelity", type=_rho, metavar="RHO",
                    help="only datasets whose card records a fidelity study (`distillhub fidelity`) in which the "
                         "one-step score's Spearman rho against RL training is at least RHO (-1 to 1)")
    ls.add_argument("--sort", choices=SORT_KEYS, default="name",
                    help="order of the rows: name (default), lambda or normalised (best score first), fidelity "
                         "(highest Spearman rho first; datasets without a study last)")
    ls.add_argument("--json", action="store_true", help="print JSON")


SORT_KEYS = ("name", "lambda", "normalised", "fidelity")


def _rho(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not -1.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a Spearman rho is a number from -1 to 1, got {text!r}")
    return value


def _sort(df, key: str):
    """``df`` ordered by ``key`` (see SORT_KEYS), best first, rows without a value last, ties by name."""
    if key == "name" or not len(df):
        return df
    import math

    def number(v) -> float:  # a rho, or "1,234.5 ± 6.7" / "" -> the number before the ±; nan for none
        if v is None or isinstance(v, float):
            return math.nan if v is None else v
        text = str(v).strip()
        return float(text.split(" ")[0].replace(",", "")) if text else math.nan

    values = [number(v) for v in df[key]]
    order = sorted(range(len(df)), key=lambda i: (math.isnan(values[i]), 0.0 if math.isnan(values[i]) else -values[i],
                                                  df["name"].iloc[i]))
    return df.iloc[order].reset_index(drop=True)


def run_list(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import list_datasets

    df = with_normalised(list_datasets(task=args.task, k=args.k, namespace=args.namespace, tag=args.tag,
                                       min_fidelity=args.min_fidelity))
    df = _sort(df, args.sort)
    if not args.json:
        import pandas as pd

        df = df.assign(fidelity=df["fidelity"].map(lambda v: "" if v is None or pd.isna(v) else f"{v:.2f}"))
    _print_frame(df.drop(columns=["tags", "reference"]) if not args.json else df, args.json, "no dataset matches")
    return 0


def with_normalised(df):
    """The listing with each card's recorded score normalised by its task's references (``normalised``, blank
    where the task has none or the card records no score) and what it was normalised by (``reference``)."""
    from distillhub.references import normalise, recorded_result
    from distillhub.registry.index import load_index

    index = load_index()
    rows = []
    for name in df["name"]:
        meta = index[name].card.meta
        result = recorded_result(meta)
        rows.append(normalise(str(meta["task"].get("name")), result["mean"] if result else None))
    at = list(df.columns).index("lambda") + 1 if "lambda" in df.columns else len(df.columns)
    df = df.copy()
    df.insert(at, "normalised", [f"{n.value:.1f}" if n.value is not None else "" for n in rows])
    df["reference"] = [n.label for n in rows]
    return df


def _search_args(se: Parser) -> None:
    se.add_argument("text", metavar="TEXT")
    se.add_argument("--json", action="store_true", help="print JSON")


def run_search(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import search

    _print_frame(search(args.text), args.json, f"no dataset matches `{args.text}`")
    return 0


def _show_args(sh: Parser) -> None:
    sh.add_argument("name", metavar="NAME", help="e.g. centipede-k10 or rl2sl/cartpole-3d-k4")
    sh.add_argument("--json", action="store_true", help="print the card's metadata as JSON")
    sh.add_argument("--plot", action="store_true",
                    help="draw the instances and their labels to a PNG instead of printing the card (NAME may also "
                    "be a dataset folder; a registered name is pulled first)")
    sh.add_argument("-o", "--output", metavar="FILE.png", help="with --plot: the PNG to write (default: ./NAME.png)")
    add_memory_arg(sh)


def run_show(args: argparse.Namespace) -> int:
    if args.plot or args.output:
        if not args.plot:
            raise InvalidSpecError("-o/--output names the --plot picture: add --plot")
        if args.json:  # one or the other: --plot prints no card, so --json would be ignored
            raise InvalidSpecError("--json prints the card's metadata and --plot draws the dataset instead: drop one")
        from distillhub.commands.base import check_output_file

        check_output_file(args.output, inputs=[args.name])
        path, (w, h), ds = _write_dataset_plot(args.name, args.output)
        print(f"wrote {path} ({w} x {h} px): {ds.name}, sha256 {ds.card.meta.get('sha256', '')[:16]}…")
        return 0
    from distillhub.card import card_summary, format_fidelity_block
    from distillhub.registry.ops import show

    info = show(args.name)
    if args.json:
        import json

        print(json.dumps({**info["meta"], "cached_path": info["cached_path"]}, indent=2, default=str))
    else:
        print(card_summary(info["meta"], info["body"], cached_path=info["cached_path"]))
        if isinstance(info["meta"].get("fidelity"), dict):  # how far to trust the one-step score for NAS
            print(format_fidelity_block(info["meta"]["fidelity"]))
    return 0


def _pull_args(pl: Parser) -> None:
    pl.add_argument("names", nargs="+", metavar="NAME")
    pl.add_argument("--mirror", metavar="DIR", help="local folder mirroring upstream URLs (or DISTILLHUB_MIRROR)")
    pl.add_argument("--force", action="store_true", help="download again even if cached")
    pl.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_memory_arg(pl)


def run_pull(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import pull

    for name in args.names:
        ds = pull(name, mirror=args.mirror, progress=not args.no_progress, force=args.force)
        print(f"{name}: {ds.name} ({ds.task.name}, k = {ds.k}) in {ds.path}  sha256 {ds.card.meta.get('sha256', '')[:16]}…")
    return 0


def _verify_args(ve: Parser) -> None:
    ve.add_argument("names", nargs="*", metavar="NAME")


def run_verify(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import verify

    df = verify(args.names or None)
    for p in df.attrs.get("stale_staging", []):
        print(f"removed stale staging {p} (left by an interrupted pull)")
    if not len(df):
        print("nothing cached")
        return 0
    for r in df.itertuples():
        status = "ok" if r.ok else f"BROKEN: {r.actual}" if not isinstance(r.expected, str) else \
            f"MISMATCH: expected {r.expected}, got {r.actual}"  # pandas reads a missing pin as NaN
        print(f"{r.name}@{r.revision}: {status}")
    return 0 if bool(df["ok"].all()) else 1


def _rm_args(rm: Parser) -> None:
    rm.add_argument("name", metavar="NAME")


def run_rm(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import remove

    for p in remove(args.name):
        print(f"removed {p}")
    return 0


def _push_args(pu: Parser) -> None:
    pu.add_argument("path", metavar="PATH", help="artifact folder, e.g. distillhub/data/cartpole-2d-k3")
    pu.add_argument("--to", required=True, metavar="hf://ORG/REPO")
    pu.add_argument("--token", help="Hugging Face token (default: HF_TOKEN or the saved login)")
    pu.add_argument("--message", help="commit message")


def run_push(args: argparse.Namespace) -> int:
    from distillhub.registry.ops import push

    repo, rev = push(args.path, args.to, token=args.token, message=args.message)
    print(f"pushed {args.path} to hf://{repo} at revision {rev}")
    print(f"pull it with: distillhub pull hf://{repo}@{rev}")
    return 0


LIST = Command(
    "list", help="list the registered datasets",
    description="List the datasets of the registry index (cards/): ours (distillhub/...) and the "
    "paper authors' (rl2sl/...), with task, k, encoder level, source, whether cached, the "
    "lambda score recorded in the card, and that score normalised by the task's random agent and RL reference "
    "(100 * (score - random) / (reference - random); --json names the reference, or why there is none).",
    build=_list_args, run=run_list,
)
SEARCH = Command("search", help="search the registry by text",
                 description="Find registered datasets whose name, task, description or tags contain TEXT.",
                 build=_search_args, run=run_search)
SHOW = Command(
    "show", help="show a dataset's card",
    description="Print a registered dataset's card: metadata (task, k, learner, provenance, "
    "source and sha256) and its Markdown body.",
    build=_show_args, run=run_show,
)
PULL = Command(
    "pull", help="download, verify, convert and cache datasets",
    description="Resolve NAME (ours first, then the paper's; NAME@version pins), download the "
    "bytes (or take them from --mirror), verify their sha256, convert legacy files safely, and "
    "store the artifact atomically in the cache (DISTILLHUB_CACHE). A cached pinned name makes no "
    "network request. Also takes hf://org/repo@revision.",
    build=_pull_args, run=run_pull,
)
VERIFY = Command(
    "verify", help="re-hash cached datasets",
    description="Re-hash the cached copies (all, or those named) against their cards' sha256. "
    "Exit code 1 if any differs.",
    build=_verify_args, run=run_verify,
)
RM = Command("rm", help="remove a dataset from the cache",
             description="Delete the cached revisions of NAME (or only NAME@revision).", build=_rm_args, run=run_rm)
PUSH = Command(
    "push", help="publish a dataset folder to a Hugging Face dataset repo",
    description="Upload an artifact folder (dataset.safetensors + README.md card) to a Hugging "
    "Face dataset repo, creating it if needed, and print the pinned revision to pull it by. "
    "HF_ENDPOINT selects the server, HF_TOKEN (or --token) authenticates.",
    build=_push_args, run=run_push,
)


def _write_dataset_plot(ref: str | os.PathLike, output: str | os.PathLike | None = None, *,
                       max_instances: int | None = None) -> tuple[Path, tuple[int, int], Dataset]:
    """Load ``ref`` (a name, pulled on first use, or a dataset folder), draw it with
    :func:`dataset_figure` and write ``output`` (default ``./NAME.png``); returns the path, its pixel
    size and the dataset drawn."""
    from distillhub.plots import check_png_path, dataset_figure, figure_pixels, save_figure
    from distillhub.registry import load_dataset

    if output is not None:
        check_png_path(output)  # before anything is pulled or drawn
    ds = load_dataset(ref)
    fig = dataset_figure(ds, max_instances=max_instances)
    from distillhub.errors import strip_control

    path = save_figure(fig, output if output is not None else f"{strip_control(ds.name).replace('/', '-')}.png")
    return path, figure_pixels(fig), ds
