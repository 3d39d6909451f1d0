"""Tables: many cells at once, experiment definitions in ``eval/``, and output formats."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from distillhub.dataset import Dataset
from distillhub.envs.tasks import parse_task
from distillhub.errors import DistillhubError, InvalidSpecError, UnknownNameError
from distillhub.evaluate.core import RANDOM_AGENT, CellPlan, CellResult, evaluate_random, plan_cell, play_task
from distillhub.evaluate.guards import preflight, preflight_random
from distillhub.evaluate.options import EvalOptions
from distillhub.executors.base import Executor, Job
from distillhub.learners.distributions import Distribution, get_distribution, grid_distributions, parse_arch_grid
from distillhub.learners.spec import LearnerSpec

__all__ = ["FORMATS", "Experiment", "evaluate_arch_grid", "evaluate_table", "load_experiment", "render", "run_experiment"]

FORMATS = ("table", "md", "csv", "latex", "json")


def evaluate_table(
    datasets: Sequence[Dataset],
    distributions: Sequence[str | Distribution],
    options: EvalOptions | None = None,
    *,
    progress: bool = False,
    executor: str | Executor | None = None,
    **settings: Any,
) -> pd.DataFrame:
    """One row per (dataset, distribution) cell, plus one random-agent row per dataset if
    ``random_agent``. ``distributions`` is a sequence of names, specs or :class:`Distribution` objects; a
    bare string is one. The cells are evaluated with ``options``, and ``settings`` (``n_learners=20``)
    replace its fields by name (:class:`~distillhub.evaluate.options.EvalOptions`). ``executor`` runs the
    cells' chunks (``local``, the default, or ``ray``: every chunk of every cell at once; the same table)."""
    opts = EvalOptions.of(options, **settings)
    if isinstance(distributions, (str, Distribution)):
        distributions = [distributions]
    dists = [get_distribution(d) if isinstance(d, str) else d for d in distributions]
    if not dists:
        raise InvalidSpecError("no learner distribution given; name at least one, e.g. lambda")
    for ds in datasets:  # every cell's options, arguments and memory, before the first cell runs
        opts.check(ds)
        for dist in dists:
            _preflight(ds, dist, opts)
        if opts.random_agent:
            _preflight_random(ds, opts)
    cells: list[CellPlan | Job] = []
    for ds in datasets:
        cells += [plan_cell(ds, dist, **opts.cell_kwargs()) for dist in dists]
        if opts.random_agent:
            cells.append(_random_job(ds, opts))
    return pd.DataFrame([r.row() for r in run_cells(cells, executor, progress=progress, desc="evaluating")])


def evaluate_arch_grid(
    dataset: Dataset,
    grid: str | dict[str, list[int]],
    options: EvalOptions | None = None,
    *,
    base: LearnerSpec | None = None,
    paper_rows: bool = False,
    progress: bool = False,
    executor: str | Executor | None = None,
    **settings: Any,
) -> pd.DataFrame:
    """One row per (L, h) cell of ``grid`` (``L=0..5,h=32..256``), with ``L`` and ``h`` columns, plus the
    random agent's row (``L`` and ``h`` empty) if ``random_agent``; ``options``, ``settings`` and
    ``executor`` as in :func:`evaluate_table`."""
    opts = EvalOptions.of(options, **settings)
    grid = parse_arch_grid(grid) if isinstance(grid, str) else grid
    cells = grid_distributions(grid, base or LearnerSpec(), paper_rows=paper_rows)
    opts.check(dataset)
    for _, _, dist in cells:  # every cell's arguments and memory, before the first cell runs
        _preflight(dataset, dist, opts)
    if opts.random_agent:
        _preflight_random(dataset, opts)
    work: list[CellPlan | Job] = [plan_cell(dataset, dist, **opts.cell_kwargs()) for _, _, dist in cells]
    if opts.random_agent:
        work.append(_random_job(dataset, opts))
    results = run_cells(work, executor, progress=progress, desc=f"grid {dataset.name}")
    rows = [{"L": L, "h": h, **r.row()} for (L, h, _), r in zip(cells, results, strict=False)]
    if opts.random_agent:
        rows.append({"L": None, "h": None, **results[-1].row()})
    df = pd.DataFrame(rows)
    return df.astype({"L": "Int64", "h": "Int64"}) if opts.random_agent else df


def run_cells(cells: Sequence[CellPlan | Job], executor: str | Executor | None = None, *, progress: bool = False,
              desc: str = "evaluating") -> list[CellResult]:
    """Every cell's result, in order: a :class:`~distillhub.evaluate.core.CellPlan`'s chunks, or a job that
    returns a whole :class:`~distillhub.evaluate.core.CellResult` (the random agent), all handed to the
    executor as one list, so that Ray runs chunks of different cells at once."""
    from distillhub.executors import get_executor

    jobs: list[Job] = []
    spans = []
    for cell in cells:
        part = cell.jobs() if isinstance(cell, CellPlan) else [cell]
        spans.append((len(jobs), len(jobs) + len(part)))
        jobs += part
    out = get_executor(executor).run(jobs, desc=desc, unit="chunk", progress=progress)
    return [cell.finish(out[a:b]) if isinstance(cell, CellPlan) else out[a] for cell, (a, b) in zip(cells, spans, strict=True)]


def _preflight(dataset: Dataset, dist: Distribution, opts: EvalOptions) -> None:
    preflight(dataset, dist, n_learners=opts.n_learners, n_episodes=opts.n_episodes, seed=opts.seed,
              max_steps=opts.max_steps, max_envs=opts.max_envs)


def _preflight_random(dataset: Dataset, opts: EvalOptions) -> None:
    preflight_random(play_task(dataset, opts.pipeline), n_agents=opts.n_learners, n_episodes=opts.n_episodes,
                     seed=opts.seed)


def _random_job(dataset: Dataset, opts: EvalOptions) -> Job:
    """The uniform random agent on the task ``dataset``'s learners play, as a job giving its table row's cell."""
    return Job(evaluate_random, (play_task(dataset, opts.pipeline),), {**opts.random_kwargs(), "dataset_name": dataset.name},
               label=f"{dataset.name} / {RANDOM_AGENT}")


def grid_pivot(long: pd.DataFrame) -> pd.DataFrame:
    """An architecture grid's paper layout (Table 5): rows ``L=...``, columns ``h=...``, cells the mean score
    (rounded to 0.1); the random agent's row, if any, is left out."""
    cells = long[long["distribution"] != RANDOM_AGENT].astype({"L": int, "h": int})
    wide = cells.pivot(index="L", columns="h", values="mean").round(1)
    wide.columns = [f"h={c}" for c in wide.columns]
    wide.index = [f"L={i}" for i in wide.index]
    return wide


# ---------------------------------------------------------------------- experiment definitions
@dataclass
class Experiment:
    """An experiment definition read from ``eval/<name>.yaml``."""

    name: str
    title: str
    kind: str  # "table" | "arch-grid" | "random-agent"
    path: Path
    datasets: list[dict[str, str]] = field(default_factory=list)
    distributions: list[str] = field(default_factory=list)
    tasks: list[str] = field(default_factory=list)
    grid: str = ""
    learner: str = ""
    paper_rows: bool = False
    n_learners: int = 100
    n_episodes: int = 100
    seed: int = 0
    notes: list[str] = field(default_factory=list)
    paper: dict[str, Any] = field(default_factory=dict)
    obs_norm: str | dict = "auto"  # a name (auto, dataset, warmup, fixed-point) or {method: fixed-point, tol: ...}
    random_agent: bool = False
    mirror: str = ""
    rows: list[dict[str, Any]] = field(default_factory=list)
    columns: list[str] = field(default_factory=list)
    convergence: bool = False
    runs: list[dict[str, str]] = field(default_factory=list)
    within: list[dict[str, Any]] = field(default_factory=list)  # comparison: {column, paper, sigmas} checks
    fidelity: dict[str, Any] = field(default_factory=dict)  # fidelity: FidelitySettings fields, plus ppo: {...}

    @property
    def results_dir(self) -> Path:
        """Where ``distillhub table`` writes this definition's results by default: ``results/`` beside it."""
        return self.path.parent / "results"

    def resolve(self, ref: str) -> Path:
        p = Path(ref)
        return p if p.is_absolute() else (self.path.parent / p).resolve()


_KINDS = ("table", "arch-grid", "random-agent", "comparison", "cost", "fidelity")


def load_experiment(path: str | Path) -> Experiment:
    path = Path(path)
    if path.is_dir():
        raise DistillhubError(f"{path} is a folder; name an experiment definition such as eval/table1.yaml")
    if not path.exists() and path.with_suffix(".yaml").exists():
        path = path.with_suffix(".yaml")
    if not path.is_file():
        stems = sorted(p.stem for p in path.parent.glob("*.yaml")) if path.parent.is_dir() else []
        raise UnknownNameError("experiment", str(path), [str(path.parent / k) for k in stems])
    if path.stat().st_size > _MAX_DEFINITION_BYTES:
        raise InvalidSpecError(f"{path}: {path.stat().st_size} bytes is no experiment definition (at most "
                               f"{_MAX_DEFINITION_BYTES})")
    try:
        d = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InvalidSpecError(f"{path}: not a UTF-8 text file") from None
    except (yaml.YAMLError, RecursionError) as exc:
        raise DistillhubError(f"{path}: not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(d, dict) or d.get("kind") not in _KINDS:
        raise DistillhubError(f"{path}: field `kind` must be one of {', '.join(_KINDS)}")
    known = set(Experiment.__dataclass_fields__) - {"path", "name"}
    unknown = set(d) - known
    if unknown:
        raise DistillhubError(f"{path}: unknown field(s) {', '.join(sorted(unknown, key=str))}")
    _check_definition(d, path)
    return Experiment(name=path.stem, path=path, **d)


_MAX_DEFINITION_BYTES = 1 << 20
# field -> what each item of the list must be
_LISTS = {"datasets": dict, "distributions": str, "tasks": str, "notes": str, "rows": dict, "columns": str,
          "runs": dict, "within": dict}
_SCALARS: dict[str, type | tuple[type, ...]] = {
    "title": str, "grid": str, "learner": str, "mirror": str, "paper_rows": bool, "random_agent": bool,
    "convergence": bool, "paper": dict, "obs_norm": (str, dict),
}
# kind -> the list fields it cannot do without
_NEEDS = {"table": ("datasets", "distributions"), "arch-grid": ("datasets",), "random-agent": ("tasks",),
          "comparison": ("rows", "columns"), "cost": ("runs",)}


def _check_definition(d: dict[str, Any], path: Path) -> None:
    """Every field's type and range, so that a malformed definition is one line before anything runs
    (not a traceback from the middle of a table)."""
    from distillhub.limits import check_name

    def bad(msg: str) -> InvalidSpecError:
        return InvalidSpecError(f"{path}: {msg}")

    def shown(v: Any) -> str:
        return repr(v) if isinstance(v, (int, float, str)) and len(repr(v)) < 40 else type(v).__name__

    if not isinstance(d.get("title"), str):
        raise bad(f"field `title` must be a string, got {shown(d.get('title'))}")
    for key, types in _SCALARS.items():
        if key in d and key != "title" and not isinstance(d[key], types):
            raise bad(f"field `{key}` must be {getattr(types, '__name__', 'a string or a mapping')}, got {shown(d[key])}")
    for key in ("n_learners", "n_episodes", "seed"):
        if key in d:
            v, low = d[key], 0 if key == "seed" else 1
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= low):
                raise bad(f"field `{key}` must be an integer >= {low}, got {shown(v)}")
    for key, item in _LISTS.items():
        if key not in d:
            continue
        if not isinstance(d[key], list):
            raise bad(f"field `{key}` must be a list (e.g. `{key}: [...]`), got {shown(d[key])}")
        for i, v in enumerate(d[key]):
            if not isinstance(v, item):
                hint = " such as {label: 2D k=3, source: cartpole-2d-k3}" if key == "datasets" else ""
                raise bad(f"`{key}[{i}]` must be a {'mapping' if item is dict else 'string'}{hint}, got {shown(v)}")
    for key in _NEEDS.get(d["kind"], ()):
        if not d.get(key):
            raise bad(f"a `{d['kind']}` definition needs a non-empty `{key}` list")
    for i, e in enumerate(d.get("datasets") or []):
        if not (isinstance(e.get("source"), str) and e["source"].strip()):
            raise bad(f"`datasets[{i}]` needs a `source` (a dataset name, folder or .pt file), got {shown(e.get('source'))}")
        check_name(e["source"], f"{path}: `datasets[{i}].source`")
        if not isinstance(e.get("label", ""), str) or set(e) - {"label", "source"}:
            raise bad(f"`datasets[{i}]` takes a string `label` and a `source`, got {sorted(map(str, e))}")
    if d.get("mirror"):
        check_name(d["mirror"], f"{path}: `mirror`")
    # a repeated row or column would be two cells in one place of the table
    rows = {"datasets": [e.get("label") or e.get("source") for e in d.get("datasets") or []],
            "rows": [r.get("label") for r in d.get("rows") or []]}
    for key, items in {**rows, **{k: d.get(k) or [] for k in ("distributions", "tasks", "columns")}}.items():
        repeated = sorted({str(v) for v in items if items.count(v) > 1})
        if repeated:
            fix = "give each entry its own `label`" if key == "datasets" else "name each once"
            raise bad(f"`{key}` repeats {', '.join(f'`{r}`' for r in repeated)}: {fix}")
    for name in d.get("distributions") or []:
        get_distribution(name)  # an unknown name fails here, with a did-you-mean
    if d["kind"] == "arch-grid":
        if not d.get("grid"):
            raise bad("an `arch-grid` definition needs a `grid`, e.g. grid: \"L=0..5,h=32..256\"")
        parse_arch_grid(d["grid"])
    if d.get("learner"):
        LearnerSpec.parse(d["learner"])
    for t in d.get("tasks") or []:
        parse_task(t)
    for i, r in enumerate(d.get("rows") or []):
        if not isinstance(r.get("label"), str) or not isinstance(r.get("cells", {}), dict) or any(
                not isinstance(c, dict) for c in r.get("cells", {}).values()):
            raise bad(f"`rows[{i}]` needs a string `label` and `cells` mapping columns to mappings")
    for i, r in enumerate(d.get("runs") or []):
        if not (isinstance(r.get("run"), str) and isinstance(r.get("label"), str)):
            raise bad(f"`runs[{i}]` needs a string `run` (a run folder) and a string `label`")


def _dataset_ref(exp: Experiment, entry: dict[str, str]) -> Dataset:
    from distillhub.registry import load_dataset

    src = entry["source"]
    local = src.endswith((".pt", ".ckpt")) or src.startswith((".", "/"))
    mirror = exp.resolve(exp.mirror) if exp.mirror else None
    ds = load_dataset(exp.resolve(src) if local else src, mirror=mirror)
    if "label" in entry:
        ds.card.meta["name"] = entry["label"]
    return ds


def run_experiment(exp: Experiment, *, n_learners: int | None = None, n_episodes: int | None = None,
                   seed: int | None = None, device: str | None = "cpu", progress: bool = False,
                   executor: str | Executor | None = None,
                   reuse: str | Path | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a definition; return (long rows, the paper-shaped wide table). ``executor`` runs the cells
    (see :func:`evaluate_table`) and a fidelity study's ground truth. ``reuse``: a comparison's saved
    ``NAME.json``, whose cells of the same definition are copied instead of evaluated (see
    :func:`saved_cell`)."""
    opts = EvalOptions(n_learners=n_learners or exp.n_learners, n_episodes=n_episodes or exp.n_episodes,
                       seed=exp.seed if seed is None else seed, device=device, obs_norm=exp.obs_norm,
                       random_agent=exp.random_agent)
    saved = None
    if reuse is not None:
        if exp.kind != "comparison":
            raise DistillhubError(f"--reuse copies cells of a comparison table (such as eval/table4.yaml); {exp.path} "
                                  f"is a {exp.kind} table: run it without --reuse")
        saved = _saved_rows(Path(reuse))
    if exp.kind == "table":
        datasets = [_dataset_ref(exp, e) for e in exp.datasets]
        names = [ds.name for ds in datasets]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:  # two sources whose cards carry one name would be one row
            raise InvalidSpecError(f"{exp.path}: datasets {', '.join(f'`{n}`' for n in repeated)} appear twice in "
                                   "the table: give each entry its own `label`")
        long = evaluate_table(datasets, exp.distributions, opts, progress=progress, executor=executor)
        wide = pivot(long, index="dataset", columns="distribution", order=[d.name for d in datasets])
    elif exp.kind == "arch-grid":
        ds = _dataset_ref(exp, exp.datasets[0])
        base = LearnerSpec.parse(exp.learner) if exp.learner else LearnerSpec()
        long = evaluate_arch_grid(ds, exp.grid, opts, base=base, paper_rows=exp.paper_rows, progress=progress,
                                  executor=executor)
        wide = grid_pivot(long)
    elif exp.kind == "comparison":
        long, wide = _comparison(exp, opts, progress, executor, saved)
    elif exp.kind == "cost":
        long, wide = _cost(exp)
    elif exp.kind == "fidelity":
        long, wide = _fidelity(exp, n_learners, n_episodes, seed, progress, executor)
    else:
        jobs = [Job(evaluate_random, (parse_task(t),), opts.random_kwargs(), label=t) for t in exp.tasks]
        long = pd.DataFrame([r.row() for r in run_cells(jobs, executor, progress=progress, desc="random agent")])
        wide = pivot(long, index="dataset", columns="distribution", order=exp.tasks)
    return long, wide


def write_results(exp: Experiment, long: pd.DataFrame, wide: pd.DataFrame, out_dir: str | Path) -> list[Path]:
    """Write a run of ``exp`` into ``out_dir`` (created if need be): ``NAME.md`` (title, notes, cell sizes and
    wall time, the wide table, and a kind's further section: a fidelity study's groups), ``NAME.csv`` and ``NAME.json`` (the long rows), ``NAME-archs.csv`` for a
    fidelity study (every architecture's scores) and ``NAME.png`` where the kind has a picture. Returns the
    paths written, in that order."""
    from distillhub.plots import write_table_plot

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    header = f"# {exp.title}\n\n" + "".join(f"- {n}\n" for n in exp.notes)
    sizes = long[["n_learners", "n_episodes", "seed"]].dropna().drop_duplicates()
    if len(sizes) == 1:
        n, m, seed = (int(v) for v in sizes.iloc[0])
        header += f"- {n} learners x {m} episodes per cell, seed {seed}, {long['seconds'].sum():.1f} s\n\n"
    else:
        header += "- cell sizes and seeds vary: see the n_learners, n_episodes and seed columns of the CSV/JSON\n\n"
    if "reused" in long.attrs:
        n_reused, n_cells = long.attrs["reused"]
        header = header.rstrip("\n") + (f"\n- {n_reused} of the {n_cells} random-agent and dataset cells were copied from the saved "
                                        "results (`--reuse`: same definition, dataset, size and seed; their seconds "
                                        "are those of the run that evaluated them)\n\n")
    extra = f"\n{long.attrs['extra_md']}" if long.attrs.get("extra_md") else ""
    texts = {".md": header + render(long, wide, "md") + "\n" + extra, ".csv": render(long, wide, "csv"),
             ".json": render(long, wide, "json")}
    if "archs" in long.attrs:  # a fidelity study: every architecture's scores beside the metrics
        texts["-archs.csv"] = long.attrs["archs"].to_csv(index=False)
    paths = []
    for suffix, text in texts.items():
        path = out_dir / f"{exp.name}{suffix}"
        path.write_text(text)
        paths.append(path)
    png = write_table_plot(exp, long, out_dir)
    return paths + ([Path(png)] if png else [])


def _run_summary(exp: Experiment, ref: str) -> dict[str, Any]:
    path = exp.resolve(ref)
    path = path / "run.json" if path.is_dir() else path
    if not path.is_file():
        raise DistillhubError(f"{exp.path}: run summary {path} not found (a distillation or `distillhub rl` run "
                              "writes OUT/run.json; copy it with its curves into eval/distillation/)")
    return json.loads(path.read_text())


def _runs_row(exp: Experiment, refs: str | list[str], where: str) -> dict[str, Any]:
    """A ``runs:`` cell: several runs (a list of folders, or one glob such as ``distillation/hopper-k64-s*``),
    as the paper reports its Table 4: the mean and standard deviation over runs of each run's final mean."""
    from distillhub.distill.multirun import summarise

    if isinstance(refs, str):
        base = exp.path.parent
        folders = sorted(str(p.relative_to(base)) for p in base.glob(refs)) if any(c in refs for c in "*?[") else [refs]
    else:
        folders = list(refs)
    if not folders:
        raise DistillhubError(f"{exp.path}: cell {where}: `runs: {refs}` matches no run folder")
    summaries = [_run_summary(exp, f) for f in folders]
    means = [float(sm["result"]["mean"]) for sm in summaries]
    first = summaries[0]["result"]
    agg = summarise(summaries)
    return {"mean": agg["mean"], "std": agg["std"], "n_learners": first.get("n_learners"), "n_episodes": first.get("n_episodes"),
            "seconds": sum(sm["seconds"] for sm in summaries),
            "note": f"mean ± std over {len(means)} {summaries[0]['algorithm']} runs of their final means "
                    f"({', '.join(f'{m:.1f}' for m in means)})"}


def convergence_epoch(evals: list[list[float]], fraction: float = 0.9) -> int | None:
    """First (meta-)epoch whose periodic score reached ``fraction`` of the way from the first
    periodic score to the best one (the first evaluation when the curve never improved)."""
    if not evals:
        return None
    first, best = evals[0][1], max(v for _, v in evals)
    target = first + fraction * (best - first)
    return int(next(e for e, v in evals if v >= target))


def _saved_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise DistillhubError(f"--reuse: {path} not found (a table's earlier run writes it); run without --reuse once")
    try:
        rows = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DistillhubError(f"--reuse: {path} is not a table's JSON ({e}); run without --reuse") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise DistillhubError(f"--reuse: {path} is not a table's JSON (a list of rows); run without --reuse")
    return rows


def cell_key(cell: dict[str, Any], opts: EvalOptions, dataset: Dataset | None) -> str | None:
    """What a comparison cell's number depends on, hashed: its definition, the cell size, seed and device,
    and the dataset's content (the card's sha256). ``None`` for a dataset without a sha256 (never reused)."""
    sha = None
    if dataset is not None:
        sha = dataset.card.meta.get("sha256")
        if not sha:
            return None
    what = {"cell": cell, "n_learners": opts.n_learners, "n_episodes": opts.n_episodes, "seed": opts.seed,
            "device": opts.device or "cpu", "dataset_sha256": sha}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]


REUSED = "(reused: same cell in the saved results)"
REUSED_LEGACY = "(reused: saved before cell keys; same row, column, size and seed)"


def _marked(note: Any, mark: str) -> str:
    """``note`` with ``mark`` once: a cell reused from results that were themselves reused keeps one mark."""
    text = note if isinstance(note, str) else ""
    for old in (REUSED, REUSED_LEGACY):
        text = text.replace(old, "")
    return " ".join(f"{text} {mark}".split())


def saved_cell(saved: list[dict[str, Any]], key: str | None, label: str, col: str, opts: EvalOptions) -> dict | None:
    """The saved row to copy for a cell, if any: the one with the same :func:`cell_key`; a row saved before
    keys were recorded matches by row, column, cell size and seed (its note says so)."""
    if key is None:
        return None
    for row in saved:
        if row.get("cell_key") == key:
            return {**row, "note": _marked(row.get("note"), REUSED)}
    for row in saved:
        if ("cell_key" not in row and row.get("dataset") == label and row.get("distribution") == col
                and row.get("n_learners") == opts.n_learners and row.get("n_episodes") == opts.n_episodes
                and row.get("seed") == opts.seed):
            return {**row, "cell_key": key,
                    "note": _marked(row.get("note"), REUSED_LEGACY)}
    return None


def _comparison(exp: Experiment, opts: EvalOptions, progress: bool, executor: str | Executor | None = None,
                saved: list[dict[str, Any]] | None = None):
    """Rows x columns where each cell is ``random: TASK``, ``dataset: REF`` (evaluated now, with
    ``distribution``, ``obs_norm``, ``max_steps``, ``precision`` and ``pipeline``), ``run: FOLDER``
    (the final result in its run.json), or ``paper: {mean, std, n_learners, n_episodes}`` (a published
    number, quoted). With ``saved`` rows, a random or dataset cell found there (:func:`saved_cell`) is
    copied, not evaluated; ``long.attrs["reused"]`` counts them."""
    long_rows: list[dict[str, Any] | None] = []
    keys: dict[int, str | None] = {}
    reused = 0
    conv: dict[tuple[str, str], int | None] = {}
    cells = [(r["label"], c, r["cells"][c]) for r in exp.rows for c in exp.columns if c in r.get("cells", {})]
    work: list[CellPlan | Job] = []
    evaluated: list[int] = []  # long_rows' indices of the cells that are evaluated now
    for label, col, cell in cells:
        row: dict[str, Any] | None = None
        if "random" in cell or "dataset" in cell:
            ds = _dataset_ref(exp, {"source": cell["dataset"]}) if "dataset" in cell else None
            key = keys[len(long_rows)] = cell_key({**cell, "obs_norm": cell.get("obs_norm", exp.obs_norm)}, opts, ds)
            row = saved_cell(saved, key, label, col, opts) if saved is not None else None
            reused += row is not None
        if row is not None:
            pass
        elif "random" in cell:
            kwargs = {**opts.replace(max_steps=cell.get("max_steps")).random_kwargs(), "dataset_name": label}
            work.append(Job(evaluate_random, (parse_task(cell["random"]),), kwargs, label=f"{label} / {col}"))
        elif "dataset" in cell:
            assert ds is not None
            cell_opts = opts.replace(obs_norm=cell.get("obs_norm", exp.obs_norm), max_steps=cell.get("max_steps"),
                                     precision=cell.get("precision", "float32"), pipeline=cell.get("pipeline"))
            work.append(plan_cell(ds, cell.get("distribution", "lambda"), **cell_opts.cell_kwargs()))
        elif "paper" in cell:
            quoted = cell["paper"]
            row = {"mean": quoted["mean"], "std": quoted.get("std"), "n_learners": quoted.get("n_learners"),
                   "n_episodes": quoted.get("n_episodes"), "note": "the paper's number, quoted"}
        elif "runs" in cell:
            row = _runs_row(exp, cell["runs"], f"{label} / {col}")
        elif "run" in cell:
            summary = _run_summary(exp, cell["run"])
            row = {**summary["result"], "seconds": summary["seconds"], "note": f"{summary['algorithm']} run, "
                   f"{summary['epochs']} epochs in {summary['seconds']:.0f} s on {summary['hardware']}"}
            conv[(label, col)] = convergence_epoch(summary.get("periodic_evaluations") or [])
        else:
            raise DistillhubError(f"{exp.path}: cell {label} / {col} needs one of random, dataset, run, runs, paper")
        if row is None:
            evaluated.append(len(long_rows))
        long_rows.append(None if row is None else {**row, "dataset": label, "distribution": col})
    for i, result in zip(evaluated, run_cells(work, executor, progress=progress, desc="cells"), strict=True):
        label, col, _ = cells[i]
        long_rows[i] = {**result.row(), "dataset": label, "distribution": col, "cell_key": keys[i]}
    for row in long_rows:
        if row is not None:
            row.pop("within_paper", None)  # judged again below
    long = pd.DataFrame(long_rows)
    if saved is not None:
        long.attrs["reused"] = (reused, len(keys))
    wide = pivot(long, index="dataset", columns="distribution", order=[r["label"] for r in exp.rows])
    wide = wide[[c for c in exp.columns if c in wide.columns]].fillna("—")
    if exp.within:
        counts = {}
        for check in exp.within:
            label, verdicts = within_paper(exp, long, check)
            wide[label] = ["—" if verdicts.get(lab) is None else ("yes" if verdicts[lab] else "no") for lab in wide.index]
            judged = [v for v in verdicts.values() if v is not None]
            counts[label] = f"{sum(judged)} of {len(judged)}"
        total = pd.DataFrame({c: [counts.get(c, "")] for c in wide.columns}, index=["rows within (count)"])
        wide = pd.concat([wide, total])
    if exp.convergence:
        extra = pd.DataFrame({c: {f"{lab} (epochs to convergence)": "" if conv.get((lab, c)) is None else str(conv[(lab, c)])
                                  for lab in wide.index} for c in wide.columns})
        wide = pd.concat([wide, extra])
    return long, wide


def within_paper(exp: Experiment, long: pd.DataFrame, check: dict[str, Any]) -> tuple[str, dict[str, bool | None]]:
    """A comparison's ``within`` check ``{column, paper, sigmas (default 2), label}``: for each row, is
    ``column``'s mean within ``paper``'s mean ± ``sigmas`` x its std (``None`` where either number or the
    paper's std is missing)? Returns the check's column label and the verdict per row, and records each
    verdict as ``within_paper`` on ``column``'s long rows (in place)."""
    bad = sorted(k for k in ("column", "paper") if check.get(k) not in exp.columns)
    extra = sorted(set(check) - {"column", "paper", "sigmas", "label"})
    if bad or extra:
        raise DistillhubError(f"{exp.path}: a `within` check needs `column` and `paper` naming columns of the table "
                              f"(optionally `sigmas` and `label`); got {check}")
    col, ref, k = check["column"], check["paper"], float(check.get("sigmas", 2))
    label = check.get("label", f"{col} within ±{k:g} std of {ref}")
    if "within_paper" not in long.columns:
        long["within_paper"] = pd.Series(None, index=long.index, dtype=object)
    verdicts: dict[str, bool | None] = {}
    for lab in dict.fromkeys(r["label"] for r in exp.rows):
        ours = long[(long["dataset"] == lab) & (long["distribution"] == col)]
        paper = long[(long["dataset"] == lab) & (long["distribution"] == ref)]
        ok = None
        if len(ours) and len(paper) and pd.notna(paper["std"].iloc[0]) and pd.notna(ours["mean"].iloc[0]):
            ok = bool(abs(float(ours["mean"].iloc[0]) - float(paper["mean"].iloc[0])) <= k * float(paper["std"].iloc[0]))
            long.loc[ours.index, "within_paper"] = ok
        verdicts[lab] = ok
    return label, verdicts


def _fidelity(exp: Experiment, n_learners: int | None, n_episodes: int | None, seed: int | None, progress: bool,
              executor: str | Executor | None = None):
    """A fidelity study (:func:`distillhub.fidelity.study.run_fidelity`) of the definition's one dataset
    with its ``fidelity:`` settings (``--agents``/``--episodes``/``--seed`` override the one-step cells').
    The long rows are the metrics; ``long.attrs["archs"]`` holds every architecture's scores."""
    from dataclasses import replace

    from distillhub.fidelity.study import run_fidelity, settings_from_mapping

    if len(exp.datasets) != 1:
        raise DistillhubError(f"{exp.path}: a fidelity study names exactly one dataset under `datasets`")
    settings, ppo = settings_from_mapping(exp.fidelity, where=str(exp.path))
    given = (("learners", n_learners), ("episodes", n_episodes), ("seed", seed))
    overrides: dict[str, Any] = {k: v for k, v in given if v is not None}
    result = run_fidelity(_dataset_ref(exp, exp.datasets[0]), replace(settings, **overrides), ppo=ppo, progress=progress,
                          executor=executor)
    long = result.metrics.copy()
    long.attrs["archs"] = result.archs
    long.attrs["extra_md"] = result.groups_markdown()  # where the one-step score mis-ranks, after the table
    exp.notes = [result.summary(), *exp.notes, *result.notes()]
    return long, result.table()


def _cost(exp: Experiment):
    """Table 3: per run, seconds per (meta-)epoch, seconds per k-shot training of one learner,
    iterations and datapoints, as measured by the runs themselves (their run.json)."""
    rows = []
    for entry in exp.runs:
        s = _run_summary(exp, entry["run"])
        rows.append({
            "method": entry["label"], "algorithm": s["algorithm"], "task": s["task"],
            "seconds per epoch": s["seconds_per_epoch"],
            "k-shot training of one learner (s)": s.get("kshot_seconds_per_learner"),
            "iterations": s["epochs"], "datapoints": s["datapoints"], "hardware": s["hardware"],
            "n_learners": s["result"].get("n_learners"), "n_episodes": s["result"].get("n_episodes"),
            "seed": s["result"].get("seed"), "seconds": s["seconds"],
        })
    long = pd.DataFrame(rows)
    wide = long.set_index("method")[["seconds per epoch", "k-shot training of one learner (s)", "iterations",
                                     "datapoints", "hardware"]]
    wide.index.name = None
    return long, wide.astype(object).fillna("")


def pivot(long: pd.DataFrame, *, index: str, columns: str, order: list[str] | None = None) -> pd.DataFrame:
    """The paper's layout: one cell per (row, column), ``mean ± std``."""
    cells = long.assign(cell=[f"{a:.1f} ± {b:.1f}" if pd.notna(b) else f"{a:.1f}" for a, b in zip(long["mean"], long["std"])])
    wide = cells.pivot(index=index, columns=columns, values="cell")
    wide = wide[list(dict.fromkeys(long[columns]))]
    if order:
        wide = wide.loc[[o for o in dict.fromkeys(order) if o in wide.index]]
    wide.columns.name = None
    return wide


# ---------------------------------------------------------------------- formats
def _latex(df: pd.DataFrame, index: bool) -> str:
    def esc(v: Any) -> str:
        return str(v).replace("\\", r"\textbackslash{}").replace("&", r"\&").replace("%", r"\%").replace("_", r"\_").replace("#", r"\#").replace("±", r"$\pm$")

    cols = ([df.index.name or ""] if index else []) + [str(c) for c in df.columns]
    lines = [r"\begin{tabular}{" + "l" * len(cols) + "}", r"\toprule", " & ".join(map(esc, cols)) + r" \\", r"\midrule"]
    for idx, row in df.iterrows():
        vals = ([idx] if index else []) + list(row.values)
        lines.append(" & ".join(esc(v) for v in vals) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def render(long: pd.DataFrame, wide: pd.DataFrame | None, fmt: str) -> str:
    """``table``/``md``/``latex`` render the wide table (or the long one); ``csv``/``json`` the long rows."""
    if fmt not in FORMATS:
        raise InvalidSpecError(f"unknown format `{fmt}`; choose one of {', '.join(FORMATS)}")
    if fmt == "csv":
        return long.to_csv(index=False)
    if fmt == "json":
        return json.dumps(json.loads(long.to_json(orient="records")), indent=2) + "\n"
    show = wide if wide is not None else long
    index = wide is not None
    if fmt == "md":
        return show.to_markdown(index=index) + "\n"
    if fmt == "latex":
        return _latex(show, index)
    return show.to_string(index=index) + "\n"


def render_eval(long: pd.DataFrame, wide: pd.DataFrame | None, fmt: str) -> str:
    """What ``distillhub eval`` prints: for ``table``, the wide grid (if any) above the rows a terminal reader
    wants (:func:`brief`) and the cells' notes, one per line; otherwise :func:`render` (the wide grid only
    in ``md`` and ``latex``)."""
    if fmt != "table":
        return render(long, wide if fmt in ("md", "latex") else None, fmt)
    text = brief(long).to_string(index=False) + "\n"
    if wide is not None:
        text = wide.to_string() + "\n\n" + text
    notes = sorted({n for n in long.get("note", []) if n})
    return text + "".join(f"note: {n}\n" for n in notes)


def brief(long: pd.DataFrame) -> pd.DataFrame:
    """The long rows with the columns a terminal reader wants."""
    keep = ["dataset", "distribution", "L", "h", "n_learners", "n_episodes", "mean", "std", "iqm", "ci_low", "ci_high", "seconds"]
    out = long[[c for c in keep if c in long.columns]].copy()
    for c in ("mean", "std", "iqm", "ci_low", "ci_high"):
        out[c] = out[c].round(1)
    return out


__all__ += ["RANDOM_AGENT", "brief", "grid_pivot", "pivot", "render_eval", "within_paper", "write_results"]
