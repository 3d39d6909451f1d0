"""Experiment definitions: ``eval/<name>.yaml`` read, bounded and checked before anything runs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from distillhub.dataset import Dataset
from distillhub.errors import DistillhubError, InvalidSpecError, UnknownNameError
from distillhub.learners.distributions import get_distribution, parse_arch_grid
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import MAX_TEXT_BYTES
from distillhub.safeload import read_yaml
from distillhub.tasks import parse_task

__all__ = ["Experiment", "dataset_ref", "load_experiment"]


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
    details: list[str] = field(default_factory=list)  # comparison: what each cell shows after mean ± std (DETAILS)
    fidelity: dict[str, Any] = field(default_factory=dict)  # fidelity: FidelitySettings fields, plus ppo: {...}

    @property
    def results_dir(self) -> Path:
        """Where ``distillhub table`` writes this definition's results by default: ``results/`` beside it."""
        return self.path.parent / "results"

    def resolve(self, ref: str) -> Path:
        p = Path(ref)
        return p if p.is_absolute() else (self.path.parent / p).resolve()


_KINDS = ("table", "arch-grid", "random-agent", "comparison", "cost", "fidelity")
DETAILS = ("size", "epochs", "time")  # a comparison cell's learners x episodes, its set's (meta-)epochs, training time


def load_experiment(path: str | Path) -> Experiment:
    path = Path(path)
    if path.is_dir():
        raise DistillhubError(f"{path} is a folder; name an experiment definition such as eval/table1.yaml")
    if not path.exists() and path.with_suffix(".yaml").exists():
        path = path.with_suffix(".yaml")
    if not path.is_file():
        stems = sorted(p.stem for p in path.parent.glob("*.yaml")) if path.parent.is_dir() else []
        raise UnknownNameError("experiment", str(path), [str(path.parent / k) for k in stems])
    d = read_yaml(path, kind="experiment definition", max_bytes=_MAX_DEFINITION_BYTES, error=InvalidSpecError)
    if not isinstance(d, dict) or d.get("kind") not in _KINDS:
        raise DistillhubError(f"{path}: field `kind` must be one of {', '.join(_KINDS)}")
    known = set(Experiment.__dataclass_fields__) - {"path", "name"}
    unknown = set(d) - known
    if unknown:
        raise DistillhubError(f"{path}: unknown field(s) {', '.join(sorted(unknown, key=str))}")
    _check_definition(d, path)
    return Experiment(name=path.stem, path=path, **d)


_MAX_DEFINITION_BYTES = MAX_TEXT_BYTES
# field -> what each item of the list must be


_LISTS = {"datasets": dict, "distributions": str, "tasks": str, "notes": str, "rows": dict, "columns": str,
          "runs": dict, "within": dict, "details": str}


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
    unknown_details = [v for v in d.get("details") or [] if v not in DETAILS]
    if unknown_details:
        raise bad(f"`details` takes {', '.join(DETAILS)}, got {', '.join(map(shown, unknown_details))}")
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


def dataset_ref(exp: Experiment, entry: dict[str, str]) -> Dataset:
    from distillhub.registry import load_dataset

    src = entry["source"]
    local = src.endswith((".pt", ".ckpt")) or src.startswith((".", "/"))
    mirror = exp.resolve(exp.mirror) if exp.mirror else None
    ds = load_dataset(exp.resolve(src) if local else src, mirror=mirror)
    if "label" in entry:
        ds.card.meta["name"] = entry["label"]
    return ds
