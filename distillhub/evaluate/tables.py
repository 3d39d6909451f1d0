"""Tables: many cells at once (a dataset x distributions, an architecture grid) and their output formats."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import pandas as pd

from distillhub.dataset import Dataset
from distillhub.errors import InvalidSpecError
from distillhub.evaluate.core import RANDOM_AGENT, CellPlan, evaluate_random, plan_cell, run_cells
from distillhub.evaluate.guards import preflight_random
from distillhub.evaluate.options import EvalOptions
from distillhub.evaluate.play import play_task
from distillhub.executors.base import Executor, Job
from distillhub.learners.distributions import Distribution, check_arch_grid, get_distribution, grid_distributions
from distillhub.learners.spec import LearnerSpec

__all__ = ["FORMATS", "brief", "evaluate_arch_grid", "evaluate_table", "grid_pivot", "pivot", "render", "render_eval"]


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
    cells: list[CellPlan | Job] = []
    for ds in datasets:  # every cell planned (options, arguments, memory, learners drawn) before the first runs
        opts.check(ds)
        cells += [plan_cell(ds, dist, **opts.cell_kwargs()) for dist in dists]
        if opts.random_agent:
            _preflight_random(ds, opts)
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
    grid = check_arch_grid(grid)  # a string parsed, a mapping checked
    cells = grid_distributions(grid, base or LearnerSpec(), paper_rows=paper_rows)
    opts.check(dataset)
    # every cell planned (arguments, memory, learners drawn) before the first runs; cells that share one
    # distribution (an L = 0 row: one architecture whatever h) are evaluated once
    unique = list({id(dist): dist for _, _, dist in cells}.values())
    work: list[CellPlan | Job] = [plan_cell(dataset, dist, **opts.cell_kwargs()) for dist in unique]
    if opts.random_agent:
        _preflight_random(dataset, opts)
        work.append(_random_job(dataset, opts))
    results = run_cells(work, executor, progress=progress, desc=f"grid {dataset.name}")
    by_dist = {id(dist): r for dist, r in zip(unique, results, strict=False)}
    rows = [{"L": L, "h": h, **by_dist[id(dist)].row()} for L, h, dist in cells]
    if opts.random_agent:
        rows.append({"L": None, "h": None, **results[-1].row()})
    df = pd.DataFrame(rows)
    return df.astype({"L": "Int64", "h": "Int64"}) if opts.random_agent else df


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


def pivot(long: pd.DataFrame, *, index: str, columns: str, order: list[str] | None = None) -> pd.DataFrame:
    """The paper's layout: one cell per (row, column), ``mean ± std``."""
    cells = long.assign(cell=[f"{a:.1f} ± {b:.1f}" if pd.notna(b) else f"{a:.1f}" for a, b in zip(long["mean"], long["std"])])
    wide = cells.pivot(index=index, columns=columns, values="cell")
    wide = wide[list(dict.fromkeys(long[columns]))]
    if order:
        wide = wide.loc[[o for o in dict.fromkeys(order) if o in wide.index]]
    wide.columns.name = None
    return wide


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
    """The long rows with the columns a terminal reader wants (``truncated``, the episodes ``max_steps`` cut,
    only where some were: their scores are partial)."""
    keep = ["dataset", "distribution", "L", "h", "n_learners", "n_episodes", "mean", "std", "iqm", "ci_low", "ci_high",
            "truncated", "seconds"]
    if "truncated" in long.columns and not (pd.to_numeric(long["truncated"], errors="coerce").fillna(0) > 0).any():
        keep.remove("truncated")
    out = long[[c for c in keep if c in long.columns]].copy()
    for c in ("mean", "std", "iqm", "ci_low", "ci_high"):
        out[c] = out[c].round(1)
    return out
