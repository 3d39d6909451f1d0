"""What the site shows, gathered without rendering: the index's datasets (and its broken cards), what each one
has on this machine (bundled or cached files, preview, versions), its reference and normalised scores, the
fidelity studies and training curves that name it, and the committed results tables.

Nothing here touches the network or imports torch: cards are read as text, files are looked at, not loaded.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

from distillhub.artifact import CARD_FILE, PREVIEW_FILE, TENSORS_FILE
from distillhub.card import parse_card, read_card_text
from distillhub.errors import DistillhubError, one_line
from distillhub.references import Normalised, TaskReferences, normalise, recorded_result, references_for
from distillhub.registry import cache
from distillhub.registry.index import NAMESPACES, IndexEntry, index_dir, read_index_card
from distillhub.registry.sources import source_for
from distillhub.safeload import read_json, read_text

__all__ = ["BrokenCard", "Catalogue", "DatasetView", "FidelityStudy", "ResultsTable", "Version", "collect_catalogue"]

DEFAULT_RESULTS = Path("eval") / "results"
MAX_RESULTS_BYTES = 16 << 20
"""Largest results file (a table's Markdown, a fidelity study's JSON) the catalogue reads: a few hundred bytes per
cell, and the largest grid has a few hundred cells; a bigger file, a FIFO or a device there is left out, warned."""
# the paper's tables first, in their order; then the other committed results by name
_TABLE_ORDER = ("table1", "table2", "table3", "table4", "table5", "random_agent")


@dataclass(frozen=True)
class Version:
    """One version of a dataset this machine knows: the index's, or another revision in the cache."""

    revision: str
    version: str
    meta: dict[str, Any]
    folder: Path | None
    current: bool
    page: str  # the page's path inside the site, e.g. datasets/rl2sl/cartpole-2d-k3@0.9.0.html


@dataclass(frozen=True)
class FidelityStudy:
    """A fidelity study (``eval/results/fidelity*.json``) of one dataset: its proxies' rank correlations."""

    name: str
    dataset: str
    rows: list[dict[str, Any]]
    n_archs: int | None
    page: str

    @property
    def one_step(self) -> dict[str, Any] | None:
        """The one-step score's Spearman rho row (the number a NAS user trusts the dataset by)."""
        return next((r for r in self.rows if r.get("key") == "one_step" and r.get("metric") == "spearman"), None)


@dataclass
class DatasetView:
    """A registered dataset as its page shows it."""

    entry: IndexEntry
    family: str
    status: str  # bundled, cached or not cached
    folder: Path | None
    size: int | None
    size_note: str
    result: dict[str, Any] | None
    normalised: Normalised
    references: TaskReferences
    run_dir: Path | None
    fidelity: list[FidelityStudy] = field(default_factory=list)
    versions: list[Version] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.entry.name

    @property
    def meta(self) -> dict[str, Any]:
        return self.entry.card.meta

    @property
    def namespace(self) -> str:
        return self.name.split("/", 1)[0]

    @property
    def short(self) -> str:
        return self.name.split("/", 1)[1]

    @property
    def task(self) -> str:
        return str(self.meta["task"].get("name") or self.meta["task"]["env_id"])

    @property
    def page(self) -> str:
        return f"datasets/{self.namespace}/{self.short}.html"

    @property
    def preview(self) -> Path | None:
        p = self.folder / PREVIEW_FILE if self.folder is not None else None
        return p if p is not None and p.is_file() else None

    @property
    def curves(self) -> Path | None:
        """The run's curves: its own curves.png (the project's plotting drew it), else its curves.csv to draw."""
        if self.run_dir is None:
            return None
        for f in ("curves.png", "curves.csv"):
            if (self.run_dir / f).is_file():
                return self.run_dir / f
        return None


@dataclass(frozen=True)
class BrokenCard:
    """A card of the index that does not parse or validate: listed with its one-line error."""

    path: Path
    name: str
    error: str


@dataclass(frozen=True)
class ResultsTable:
    """One committed results file ``NAME.md`` (and its ``.png``, ``.csv``, ``.json`` where they exist)."""

    name: str
    title: str
    markdown: str
    files: dict[str, Path]
    definition: str | None

    @property
    def page(self) -> str:
        return f"tables/{self.name}.html"


@dataclass
class Catalogue:
    datasets: list[DatasetView]
    broken: list[BrokenCard]
    tables: list[ResultsTable]
    results_dir: Path | None
    results_note: str
    index: Path
    warnings: list[str] = field(default_factory=list)


def href(path: str) -> str:
    """A site path as a URL path (``@`` and ``/`` kept, anything odd quoted)."""
    return quote(path, safe="/@-._~")


# ---------------------------------------------------------------------------------------------- datasets
def _read_cards(root: Path) -> tuple[list[IndexEntry], list[BrokenCard]]:
    entries, broken = [], []
    for path in sorted(root.glob("*/*.md")):
        try:
            entries.append(read_index_card(path, root))
        except DistillhubError as exc:
            broken.append(BrokenCard(path, path.relative_to(root).with_suffix("").as_posix(), one_line(str(exc))))
    return entries, broken


def _family(meta: dict[str, Any], families: dict[str, str]) -> str:
    """The card's ``task.family``; a card written before families were data has none, and takes the family
    another card of the same task names (``distillhub/cartpole-2d-k3`` from ``rl2sl/cartpole-2d-k3``)."""
    task = meta["task"]
    return str(task.get("family") or families.get(str(task.get("name"))) or "")


def _size(entry: IndexEntry, folder: Path | None) -> tuple[int | None, str]:
    if folder is not None and (folder / TENSORS_FILE).is_file():
        return (folder / TENSORS_FILE).stat().st_size, ""
    files = [f for f in entry.source.get("files") or [] if isinstance(f, dict)]
    sizes = [f.get("bytes") for f in files]
    if files and all(isinstance(b, int) and not isinstance(b, bool) for b in sizes):
        return sum(sizes), "upstream file" + ("s" if len(files) > 1 else "") + ", before conversion"  # type: ignore[arg-type]
    return None, ""


def _run_dir(entry: IndexEntry, eval_dir: Path | None) -> Path | None:
    """The run folder the card names (``provenance.run``, relative to ``eval/``), else, for a dataset
    distilled here, ``eval/distillation/<name>``, where ``scripts/bundle_run.py`` copies its run's curves."""
    if eval_dir is None:
        return None
    prov = entry.card.meta["provenance"]
    named = prov.get("run")
    if isinstance(named, str) and named.strip():
        candidate = eval_dir / named
    elif entry.name.startswith("distillhub/") and prov.get("kind") == "distilled":
        candidate = eval_dir / "distillation" / entry.name.split("/", 1)[1]
    else:
        return None
    return candidate if candidate.is_dir() else None


def _versions(entry: IndexEntry, folder: Path | None, warnings: list[str]) -> list[Version]:
    """The index's version and every other revision of the name in the cache (with its own card)."""
    base = f"datasets/{entry.name}"
    found = {entry.revision: Version(entry.revision, entry.version, entry.card.meta, folder, True,
                                     f"{base}@{entry.revision}.html")}
    parent = cache.entry_dir(entry.name, "x").parent
    for p in cache.cached_entries():
        if p.parent != parent or p.name in found:
            continue
        try:
            card = parse_card(read_card_text(p / CARD_FILE), source=str(p / CARD_FILE))
        except (DistillhubError, OSError) as exc:
            warnings.append(f"{p}: cached revision {p.name} of {entry.name} has no readable card ({one_line(str(exc))}); "
                            f"`distillhub rm {entry.name}@{p.name}` removes it")
            continue
        found[p.name] = Version(p.name, str(card.meta.get("version", p.name)), card.meta, p, False,
                                f"{base}@{p.name}.html")
    return sorted(found.values(), key=lambda v: (_version_key(v.version), v.revision), reverse=True)


def _version_key(text: str) -> tuple:
    return tuple((0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"[.\-+]", text))


def _dataset(entry: IndexEntry, families: dict[str, str], eval_dir: Path | None,
             studies: dict[str, list[FidelityStudy]], warnings: list[str]) -> DatasetView:
    source = source_for(entry)
    try:
        folder = source.cached()
    except (DistillhubError, OSError) as exc:
        warnings.append(f"{entry.name}: its cached copy cannot be read ({one_line(str(exc))})")
        folder = None
    status = "bundled" if folder is not None and not source.in_cache else "cached" if folder is not None else "not cached"
    size, note = _size(entry, folder)
    meta = entry.card.meta
    task = str(meta["task"].get("name") or meta["task"]["env_id"])
    result = recorded_result(meta)
    refs = references_for(task)
    view = DatasetView(entry, _family(meta, families), status, folder, size, note, result,
                       normalise(task, result["mean"] if result else None), refs, _run_dir(entry, eval_dir),
                       studies.get(entry.name, []))
    view.versions = _versions(entry, folder, warnings)
    return view


def _resolve_study_name(name: str, known: set[str]) -> str | None:
    if name in known:
        return name
    return next((f"{ns}/{name}" for ns in NAMESPACES if f"{ns}/{name}" in known), None)


# ---------------------------------------------------------------------------------------------- results
RETURN_TARGET = "return at budget"


def _studies(results: Path | None, known: set[str], warnings: list[str]) -> dict[str, list[FidelityStudy]]:
    out: dict[str, list[FidelityStudy]] = {}
    if results is None:
        return out
    for path in sorted(results.glob("fidelity*.json")):
        try:
            rows = read_json(path, kind="fidelity study's JSON", max_bytes=MAX_RESULTS_BYTES, error=DistillhubError)
        except DistillhubError as exc:
            warnings.append(f"{exc}; its study is left out")
            continue
        if not isinstance(rows, list):
            continue
        by_dataset: dict[str, list[dict[str, Any]]] = {}
        for r in rows:  # of a study's two targets the card shows the return at the budget (its page shows both)
            if (isinstance(r, dict) and isinstance(r.get("dataset"), str)
                    and r.get("target", RETURN_TARGET) == RETURN_TARGET):
                by_dataset.setdefault(r["dataset"], []).append(r)
        for ds, ds_rows in by_dataset.items():
            name = _resolve_study_name(ds, known)
            if name is None:
                continue  # a study of a dataset that is not registered (a run folder's own): its table page shows it
            n = next((r.get("n_archs") for r in ds_rows if isinstance(r.get("n_archs"), int)), None)
            out.setdefault(name, []).append(FidelityStudy(path.stem, ds, ds_rows, n, f"tables/{path.stem}.html"))
    return out


def _title(text: str, fallback: str) -> str:
    first = next((ln for ln in text.splitlines() if ln.startswith("# ")), None)
    return first[2:].strip() if first else fallback


def _tables(results: Path | None, warnings: list[str]) -> list[ResultsTable]:
    if results is None:
        return []
    tables = []
    order = {n: i for i, n in enumerate(_TABLE_ORDER)}
    for md in sorted(results.glob("*.md"), key=lambda p: (order.get(p.stem, len(order)), p.stem)):
        try:
            text = read_text(md, kind="results table", max_bytes=MAX_RESULTS_BYTES, error=DistillhubError)
        except DistillhubError as exc:
            warnings.append(f"{exc}; its table is left out")
            continue
        files = {ext: md.with_suffix(f".{ext}") for ext in ("png", "csv", "json") if md.with_suffix(f".{ext}").is_file()}
        definition = results.parent / f"{md.stem}.yaml"
        tables.append(ResultsTable(md.stem, _title(text, md.stem), text, files,
                                   f"eval/{definition.name}" if definition.is_file() else None))
    return tables


# ---------------------------------------------------------------------------------------------- all of it
def collect_catalogue(*, index: Path | None = None, results: Path | None = None) -> Catalogue:
    """Everything the site shows. ``index``: the cards folder (default: the registry's); ``results``: the
    committed results folder (default ``eval/results`` where it exists; a missing one is said on the page)."""
    warnings: list[str] = []
    root = Path(index) if index is not None else index_dir()
    results_dir: Path | None
    if results is not None:
        named, note, results_dir = Path(results), "", Path(results)
        if not named.is_dir():
            note = (f"No results folder at {named}: pass --results DIR naming the folder of NAME.md tables "
                    "(eval/results in a clone).")
            warnings.append(f"--results {named} is not a folder; the tables page says so")
            results_dir = None
    else:
        results_dir = DEFAULT_RESULTS if DEFAULT_RESULTS.is_dir() else None
        note = "" if results_dir else (f"No results folder here ({DEFAULT_RESULTS} does not exist in {Path.cwd()}): "
                                       "build from a clone's root, or pass --results DIR.")
    entries, broken = _read_cards(root) if root.is_dir() else ([], [])
    if not root.is_dir():
        warnings.append(f"the index {root} is not a folder: no dataset is listed (set DISTILLHUB_INDEX or pass --index)")
    for b in broken:
        warnings.append(f"{b.path}: {b.error}")
    families = {str(e.card.meta["task"].get("name")): str(e.card.meta["task"]["family"]) for e in entries
                if e.card.meta["task"].get("family")}
    eval_dir = results_dir.parent if results_dir is not None else None
    studies = _studies(results_dir, {e.name for e in entries}, warnings)
    datasets = [_dataset(e, families, eval_dir, studies, warnings) for e in entries]
    return Catalogue(datasets, broken, _tables(results_dir, warnings), results_dir, note, root, warnings)
