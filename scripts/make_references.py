"""Write the tasks' reference scores (random agent, RL) from the committed results: distillhub/registry/references.json.

    python scripts/make_references.py            # rewrite the file
    python scripts/make_references.py --check    # exit 1 if the file is not what the results say

Read, never typed: each experiment definition ``eval/NAME.yaml`` of kind ``random-agent`` or ``comparison`` with
saved results ``eval/results/NAME.json``. A comparison row's task is its ``{random: TASK}`` cell; the random
agent's cells give "ours" random points, cells ``{run: distillation/RUN}`` whose ``run.json`` says
``algorithm: ppo`` give "ours" RL points, and the paper columns that the definition's ``within`` pairs with
those two columns give the paper's. Of several of our random agents the one with the most episodes is kept
(the first read on a tie); of several of our PPO runs the best-scoring, since a reference stands for what RL
reaches. ``distillhub.references`` reads the file; the site and ``distillhub eval``/``list`` show it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "distillhub" / "registry" / "references.json"


def _point(kind: str, origin: str, r: dict[str, Any], source: str, algorithm: str = "") -> dict[str, Any]:
    p = {"kind": kind, "origin": origin, "mean": round(float(r["mean"]), 4),
         "std": None if r.get("std") is None else round(float(r["std"]), 4), "algorithm": algorithm,
         "n_learners": r.get("n_learners"), "n_episodes": r.get("n_episodes"), "source": source}
    for key in ("n_learners", "n_episodes"):
        p[key] = None if p[key] is None or p[key] != p[key] else int(p[key])  # NaN (a quoted paper cell) -> None
    return {k: v for k, v in p.items() if v not in (None, "")}


def _read_points(defn: Path, results: Path, eval_dir: Path) -> Iterator[tuple[str, dict[str, Any]]]:
    exp = yaml.safe_load(defn.read_text(encoding="utf-8")) or {}
    rows = json.loads(results.read_text(encoding="utf-8"))
    cell = {(r.get("dataset"), r.get("distribution")): r for r in rows if r.get("mean") is not None}
    where = results.relative_to(ROOT).as_posix() if results.is_relative_to(ROOT) else str(results)
    if exp.get("kind") == "random-agent":
        for task in exp.get("tasks") or []:
            r = cell.get((task, "random-agent"))
            if r is not None:
                yield task, _point("random", "ours", r, f"{where}: {task}")
        return
    if exp.get("kind") != "comparison":
        return

    def ppo(c: Any) -> bool:
        if not (isinstance(c, dict) and "run" in c):
            return False
        run = eval_dir / c["run"] / "run.json"
        return run.is_file() and json.loads(run.read_text(encoding="utf-8")).get("algorithm") == "ppo"

    all_cells = [(col, c) for row in exp.get("rows") or [] for col, c in (row.get("cells") or {}).items()]
    random_cols = {col for col, c in all_cells if isinstance(c, dict) and "random" in c}
    rl_cols = {col for col, c in all_cells if ppo(c)}
    paired = {w["column"]: w["paper"] for w in exp.get("within") or []}
    paper_of = {paired[c]: "random" for c in random_cols if c in paired} | {paired[c]: "rl" for c in rl_cols if c in paired}
    for row in exp.get("rows") or []:
        label, cells = row["label"], row.get("cells") or {}
        task = next((c["random"] for col, c in cells.items() if col in random_cols and "random" in c), None)
        if task is None:
            continue
        for col, c in cells.items():
            r = cell.get((label, col))
            if r is None:
                continue
            if col in random_cols and "random" in c:
                yield task, _point("random", "ours", r, f"{where}: {label}, {col}")
            elif col in rl_cols and ppo(c):
                yield task, _point("rl", "ours", r, f"{where}: {label}, {col} (run eval/{c['run']})", "ppo")
            elif col in paper_of and isinstance(c, dict) and "paper" in c:
                kind = paper_of[col]
                yield task, _point(kind, "paper", r, f"{where}: {label}, {col}", "ppo" if kind == "rl" else "")


def build_references(eval_dir: Path = ROOT / "eval") -> dict[str, Any]:
    """The references file's content, from ``eval_dir``'s definitions and ``eval_dir/results``."""
    found: dict[str, list[dict[str, Any]]] = {}
    for defn in sorted(eval_dir.glob("*.yaml")):
        results = eval_dir / "results" / f"{defn.stem}.json"
        if results.is_file():
            for task, point in _read_points(defn, results, eval_dir):
                found.setdefault(task, []).append(point)
    tasks = {}
    for task, points in sorted(found.items()):
        chosen = []
        for kind in ("random", "rl"):
            for origin in ("paper", "ours"):
                some = [p for p in points if p["kind"] == kind and p["origin"] == origin]
                if not some:
                    continue
                if kind == "random":
                    best = max(some, key=lambda p: (p.get("n_learners") or 0) * (p.get("n_episodes") or 0))
                else:
                    best = max(some, key=lambda p: p["mean"])
                chosen.append(best)  # max keeps the first of equals: the first definition read
        tasks[task] = chosen
    return {"format": 1, "generated_by": "scripts/make_references.py (from eval/*.yaml and eval/results/*.json)",
            "formula": "normalised = 100 * (score - random) / (reference - random)", "tasks": tasks}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--eval-dir", type=Path, default=ROOT / "eval", help="definitions and results/ (default: eval)")
    ap.add_argument("-o", "--output", type=Path, default=OUT, help=f"the file to write (default: {OUT.relative_to(ROOT)})")
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if the file differs from the results")
    args = ap.parse_args(argv)
    text = json.dumps(build_references(args.eval_dir), indent=1, ensure_ascii=False) + "\n"
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else ""
        if current != text:
            print(f"{args.output} is stale: run `python scripts/make_references.py`", file=sys.stderr)
            return 1
        print(f"{args.output} matches the committed results")
        return 0
    args.output.write_text(text, encoding="utf-8")
    n = len(json.loads(text)["tasks"])
    print(f"wrote {args.output} ({n} tasks)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
