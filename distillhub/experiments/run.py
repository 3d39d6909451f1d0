"""Running an experiment: every kind of table (cells, architecture grids, the random agent, comparisons of
datasets and training runs, cost, fidelity studies) computed and written to ``eval/results/``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from distillhub.errors import DistillhubError, InvalidSpecError
from distillhub.evaluate.core import (
    CellPlan,
    evaluate_random,
    plan_cell,
    run_cells,
)
from distillhub.evaluate.options import EvalOptions
from distillhub.evaluate.tables import evaluate_arch_grid, evaluate_table, grid_pivot, pivot, render
from distillhub.executors.base import Executor, Job
from distillhub.experiments.definition import Experiment, dataset_ref
from distillhub.experiments.reuse import cell_key, saved_cell, saved_rows
from distillhub.learners.spec import LearnerSpec
from distillhub.references import recorded_result
from distillhub.tasks import parse_task

__all__ = ["convergence_epoch", "run_experiment", "within_paper", "write_results"]


def run_experiment(exp: Experiment, *, n_learners: int | None = None, n_episodes: int | None = None,
                   seed: int | None = None, device: str | None = "cpu", progress: bool = False,
                   executor: str | Executor | None = None, reuse: str | Path | None = None,
                   protocol: str = "v2") -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run a definition; return (long rows, the paper-shaped wide table). ``executor`` runs the cells
    (see :func:`evaluate_table`) and a fidelity study's ground truth. ``reuse``: a comparison's saved
    ``NAME.json``, whose cells of the same definition are copied instead of evaluated (see
    :func:`saved_cell`). ``protocol``: the evaluation protocol of every cell (``v2``; ``v1`` as before it)."""
    opts = EvalOptions(n_learners=n_learners or exp.n_learners, n_episodes=n_episodes or exp.n_episodes,
                       seed=exp.seed if seed is None else seed, device=device, obs_norm=exp.obs_norm,
                       random_agent=exp.random_agent, protocol=protocol)
    saved = None
    if reuse is not None:
        if exp.kind != "comparison":
            raise DistillhubError(f"--reuse copies cells of a comparison table (such as eval/table4.yaml); {exp.path} "
                                  f"is a {exp.kind} table: run it without --reuse")
        saved = saved_rows(Path(reuse))
    if exp.kind == "table":
        datasets = [dataset_ref(exp, e) for e in exp.datasets]
        names = [ds.name for ds in datasets]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:  # two sources whose cards carry one name would be one row
            raise InvalidSpecError(f"{exp.path}: datasets {', '.join(f'`{n}`' for n in repeated)} appear twice in "
                                   "the table: give each entry its own `label`")
        long = evaluate_table(datasets, exp.distributions, opts, progress=progress, executor=executor)
        wide = pivot(long, index="dataset", columns="distribution", order=[d.name for d in datasets])
    elif exp.kind == "arch-grid":
        ds = dataset_ref(exp, exp.datasets[0])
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
    long.attrs["protocol"] = protocol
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
    protocol = long.attrs.get("protocol", "v2")
    header += f"- evaluation protocol {protocol} (distillhub's docs/protocol.md, Evaluation)\n"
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
    if "archs" in long.attrs:  # a fidelity study: every architecture's scores beside the metrics, and its settings
        texts["-archs.csv"] = long.attrs["archs"].to_csv(index=False)
        texts["-settings.json"] = json.dumps(long.attrs["settings"], indent=2) + "\n"
    paths = []
    for suffix, text in texts.items():
        path = out_dir / f"{exp.name}{suffix}"
        path.write_text(text)
        paths.append(path)
    png = write_table_plot(exp, long, out_dir)
    return paths + ([Path(png)] if png else [])


RUN_SUMMARY_KEYS = ("algorithm", "task", "epochs", "seconds", "seconds_per_epoch", "datapoints", "result", "hardware")
"""What a table reads from a run's ``run.json`` (:func:`distillhub.distill.runlog.write_run_summary` writes them all)."""


def _run_summary(exp: Experiment, ref: str) -> dict[str, Any]:
    """The ``run.json`` of the run folder (or file) ``ref``, read through :func:`distillhub.safeload.read_json` (a
    FIFO, a 2 GB file or a document nested 20,000 deep is one line) and checked to hold what a table reads."""
    from distillhub.errors import path_kind
    from distillhub.safeload import read_json

    path = exp.resolve(ref)
    path = path / "run.json" if path.is_dir() else path
    if path_kind(path) in ("nothing", "a broken symbolic link"):
        raise DistillhubError(f"{exp.path}: run summary {path} not found (a distillation or `distillhub rl` run "
                              "writes OUT/run.json; copy it with its curves into eval/distillation/)")
    where = f"{exp.path}: run summary {path}"
    summary = read_json(path, what=where, kind="run summary (run.json)", error=DistillhubError)
    if not isinstance(summary, dict):
        raise DistillhubError(f"{where} is not a run summary: expected a JSON object, got {type(summary).__name__}")
    missing = [k for k in RUN_SUMMARY_KEYS if k not in summary]
    if missing:
        raise DistillhubError(f"{where} lacks {', '.join(missing)}: is it a run's run.json? (distillhub writes "
                              f"{', '.join(RUN_SUMMARY_KEYS)})")
    result, seconds = summary["result"], summary["seconds"]
    mean = result.get("mean") if isinstance(result, dict) else None
    if (not isinstance(mean, (int, float)) or isinstance(mean, bool) or not isinstance(seconds, (int, float))
            or isinstance(seconds, bool)):
        raise DistillhubError(f"{where}: `result` must be an object with a numeric `mean` and `seconds` a number, got "
                              f"result {str(result)[:80]!r} and seconds {str(seconds)[:40]!r}")
    return summary


def _runs_row(exp: Experiment, refs: str | list[str], where: str) -> dict[str, Any]:
    """A ``runs:`` cell: several runs (a list of folders, or one glob such as ``distillation/hopper-k64-s*``),
    as the paper reports its Table 4: the mean and standard deviation over runs of each run's final mean."""
    from distillhub.distill.multirun import summarise_runs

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
    agg = summarise_runs(summaries)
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


def _comparison(exp: Experiment, opts: EvalOptions, progress: bool, executor: str | Executor | None = None,
                saved: list[dict[str, Any]] | None = None):
    """Rows x columns where each cell is ``random: TASK``, ``dataset: REF`` (evaluated now, with
    ``distribution``, ``obs_norm``, ``max_steps``, ``precision`` and ``pipeline``), ``card: REF`` (the result
    recorded on the dataset's card, not evaluated: see :func:`_card_row`; with ``run: FOLDER``, that run's curve
    gives the epochs to convergence), ``run: FOLDER`` (the final result in its run.json), ``runs: [FOLDER, ...]``
    or ``paper: {mean, std, n_learners, n_episodes}`` (a published number, quoted). With ``saved`` rows, a random
    or dataset cell found there (:func:`saved_cell`) is copied, not evaluated; ``long.attrs["reused"]`` counts
    them. The definition's ``details`` (``size``, ``epochs``, ``time``: :func:`_cell_details`) append each cell's
    learners x episodes, the (meta-)epochs of its set and its run's training time to the wide cell, so a reader sees
    which cells are small ones; every declared column is shown, "—" where no row has a cell in it."""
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
            ds = dataset_ref(exp, {"source": cell["dataset"]}) if "dataset" in cell else None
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
        elif "card" in cell:
            row = _card_row(exp, cell["card"], f"{label} / {col}")
            if "run" in cell:  # the run that made the set: its curve, for the epochs to convergence
                conv[(label, col)] = convergence_epoch(_run_summary(exp, cell["run"]).get("periodic_evaluations") or [])
        elif "runs" in cell:
            row = _runs_row(exp, cell["runs"], f"{label} / {col}")
        elif "run" in cell:
            summary = _run_summary(exp, cell["run"])
            row = {**summary["result"], "seconds": summary["seconds"], "note": f"{summary['algorithm']} run, "
                   f"{summary['epochs']} epochs in {summary['seconds']:.0f} s on {summary['hardware']}",
                   "source": cell["run"], "algorithm": summary.get("algorithm"), "epochs": summary.get("epochs"),
                   "selected_epoch": summary.get("selected_meta_epoch"), "train_seconds": summary.get("seconds")}
            conv[(label, col)] = convergence_epoch(summary.get("periodic_evaluations") or [])
        else:
            raise DistillhubError(f"{exp.path}: cell {label} / {col} needs one of random, dataset, card, run, runs, paper")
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
    if exp.details:
        for done in (r for r in long_rows if r is not None):
            text = _cell_details(done, exp.details)
            if text:
                wide.loc[done["dataset"], done["distribution"]] += f" ({text})"
    wide = wide.reindex(columns=exp.columns).astype(object).fillna("—")  # a declared column with no cell: "—"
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


def _card_row(exp: Experiment, ref: str, where: str) -> dict[str, Any]:
    """A ``card:`` cell: the result recorded on the dataset's card (its ``lambda`` row), copied, not evaluated, so
    that the table follows the card (an Atari card's result is minutes of emulator time, measured once by whoever
    wrote the card) and cannot disagree with it. The note says what the card records of the measurement: learners
    x episodes, the evaluation seed, and the seed that selected the set where the card names it."""
    ds = dataset_ref(exp, {"source": ref})
    result = recorded_result(ds.card.meta)
    if result is None:
        raise DistillhubError(f"{exp.path}: cell {where}: the card of {ref} records no result; evaluate it with "
                              f"`{{dataset: {ref}}}` instead")
    prov = ds.card.meta.get("provenance") or {}
    size = f"{result.get('n_learners')} x {result.get('n_episodes')} at evaluation seed {result.get('seed')}"
    picked = (f"; the set was selected at seed {result['selection_seed']}" if result.get("selection_seed") is not None
              else "; the card does not say which seed selected the set")
    keep = ("mean", "std", "iqm", "ci_low", "ci_high", "n_learners", "n_episodes", "seed", "seconds", "protocol",
            "selection_seed")
    return {**{k: result[k] for k in keep if k in result}, "source": ds.name,
            "algorithm": prov.get("algorithm"), "epochs": prov.get("meta_epochs"),
            "selected_epoch": prov.get("selected_meta_epoch"), "train_seconds": prov.get("wall_time_s"),
            "note": f"the result on the card of {ds.name} ({size}{picked}), not re-evaluated"}


def _whole(v: Any) -> int | None:
    """A count read from a row (None, NaN: a pandas gap, or missing: None)."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else int(v)


def _cell_details(row: dict[str, Any], details: list[str]) -> str:
    """What a comparison's ``details`` add after a cell's ``mean ± std``: ``size`` gives its learners x episodes
    (``32 x 2``), ``epochs`` the (meta-)epochs of its set (``meta-epoch 900 of 1,786`` for a snapshot taken before
    the run's end, ``849 meta-epochs`` for the last one, ``136 epochs`` for PPO), ``time`` the run's training wall
    time (``100 min``); empty where the cell has none of them (a random agent has no epochs)."""
    parts = []
    n, m = _whole(row.get("n_learners")), _whole(row.get("n_episodes"))
    if "size" in details and n is not None and m is not None:
        parts.append(f"{n} x {m}")
    epochs, picked = _whole(row.get("epochs")), _whole(row.get("selected_epoch"))
    if "epochs" in details and epochs is not None:
        unit = "meta-epoch" if row.get("algorithm") == "ppmo" else "epoch"
        parts.append(f"{unit} {picked:,} of {epochs:,}" if picked is not None and picked != epochs
                     else f"{epochs:,} {unit}s")
    train = row.get("train_seconds")
    if "time" in details and isinstance(train, (int, float)) and math.isfinite(train):
        parts.append(f"{train / 60:,.0f} min")
    return "; ".join(parts)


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
    result = run_fidelity(dataset_ref(exp, exp.datasets[0]), replace(settings, **overrides), ppo=ppo, progress=progress,
                          executor=executor)
    long = result.metrics.copy()
    long.attrs["archs"] = result.archs
    long.attrs["settings"] = result.settings_record()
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
