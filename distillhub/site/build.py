"""Rendering the catalogue into a folder of static pages (Jinja2 templates, the package's CSS and JS).

Every link is relative, so the folder works wherever it is served (a GitHub Pages project path, a Hub
Space, ``file://``); nothing is loaded from elsewhere. The folder is built beside its destination and
renamed into place, so a failed build leaves the previous site as it was.
"""

from __future__ import annotations

import json
import math
import os
import posixpath
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _package_version
from pathlib import Path, PurePosixPath
from typing import Any

from distillhub.artifact import PREVIEW_FILE
from distillhub.card import env_kwargs_text
from distillhub.errors import DistillhubError, OutputExistsError, OutputPathError, RunNotFoundError, one_line
from distillhub.references import FORMULA, ReferencePoint, normalise
from distillhub.site.catalogue import Catalogue, DatasetView, ResultsTable, Version, collect_catalogue, href

__all__ = ["MARKER", "SiteReport", "build_site", "render_site"]

MARKER = ".distillhub-site"
"""The file that marks a folder as a built site, which a later build may replace."""


@dataclass
class SiteReport:
    """What a build wrote: the folder, its pages and files, their bytes, the warnings and the time it took."""

    out: Path
    datasets: int
    broken: int
    tables: int
    pages: int = 0
    files: int = 0
    bytes: int = 0
    seconds: float = 0.0
    warnings: list[str] = field(default_factory=list)

    @property
    def summary(self) -> str:
        broken = f", {self.broken} broken card(s)" if self.broken else ""
        return (f"built {self.out}: {self.datasets} datasets{broken}, {self.tables} tables, {self.pages} pages, "
                f"{self.files} files, {self.bytes:,} bytes in {self.seconds:.1f} s; {len(self.warnings)} warning(s)")


def _version() -> str:
    try:
        return _package_version("distillhub")
    except PackageNotFoundError:
        return "0+unknown"


def _environment():
    import jinja2
    import markupsafe

    env = jinja2.Environment(loader=jinja2.PackageLoader("distillhub.site", "templates"),
                             autoescape=jinja2.select_autoescape(["html"]), undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["inline_md"] = lambda text: markupsafe.Markup(_markdown(str(text), inline=True))  # `code` in notes
    return env


def _markdown(text: str, *, inline: bool = False) -> str:
    """Markdown (CommonMark and GitHub tables) as HTML; raw HTML in it is escaped, not passed through."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    # a wide table scrolls in a region a keyboard can reach (WCAG 2.1.1): wrap each one as the templates do
    md.add_render_rule("table_open", lambda *a: '<div class="scroll" tabindex="0" role="region" '
                       'aria-label="Table (scrolls sideways)">\n<table>\n')
    md.add_render_rule("table_close", lambda *a: "</table>\n</div>\n")
    return md.renderInline(text) if inline else md.render(text)


# ---------------------------------------------------------------------------------------------- formatting
def _num(v: Any, digits: int = 1) -> str:
    """A number for a table cell; a missing one (None, NaN: no learner could act) as a dash."""
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return f"{v:,.{digits}f}" if ok else "—"


def _size(n: int | None) -> str:
    if n is None:
        return "—"
    for unit, scale in (("MB", 10**6), ("kB", 10**3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def _score(r: dict[str, Any] | None) -> str:
    if r is None:
        return "—"
    return f"{_num(r.get('mean'))} ± {_num(r.get('std'))}" if r.get("std") is not None else _num(r.get("mean"))


def _relative(target: str, page: str) -> str:
    """``target`` (a site path) as a link from ``page`` (a site path)."""
    rel = posixpath.relpath(target, posixpath.dirname(page) or ".")
    return href(rel)


def _is_url(v: Any) -> bool:
    return isinstance(v, str) and v.startswith(("https://", "http://")) and " " not in v


def _flatten(value: Any, prefix: str = "") -> list[tuple[str, str, str | None]]:
    """A card mapping as (field, text, link) rows: nested mappings as dotted fields, lists of mappings numbered."""
    rows: list[tuple[str, str, str | None]] = []
    if isinstance(value, dict):
        if not value and prefix:
            rows.append((prefix, "(empty)", None))
        for k, v in value.items():
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        for i, v in enumerate(value):
            rows += _flatten(v, f"{prefix}[{i}]")
    elif isinstance(value, list):
        rows.append((prefix, "[" + ", ".join(str(v) for v in value) + "]", None))
    else:
        text = "null" if value is None else str(value)
        rows.append((prefix, text, text if _is_url(value) else None))
    return rows


def _section(title: str, meta: dict[str, Any], keys: list[str], *, note: str = "") -> dict[str, Any]:
    rows = []
    for key in keys:
        if key in meta:
            rows += _flatten(meta[key], key)
    return {"title": title, "id": title.lower().replace(" ", "-").replace("&", "and").replace(",", ""), "rows": rows,
            "note": note}


def _sections(meta: dict[str, Any]) -> list[dict[str, Any]]:
    task = meta["task"]
    env = f"{task.get('env_id')}{env_kwargs_text(task.get('env_kwargs'))}"
    sections = [
        _section("Task and preprocessing", {"task": task, **({"observation_normalisation": meta["observation_normalisation"]}
                                                           if "observation_normalisation" in meta else {})},
                 ["task", "observation_normalisation"], note=f"Scored in {env}."),
        _section("Instances", meta, ["k", "k_min"],
                 note="k is the number of instances; k_min the fewest that can separate the task's actions."),
        _section("Learner distribution", meta, ["learner"]),
        _section("Encoder", meta, ["encoder"], note="Level 0 is full distillation; level l ships layers [0, l) trained "
                 "with the dataset."),
        _section("Inner optimiser", meta, ["inner_optimizer"]),
        _section("Provenance", meta, ["provenance"]),
        _section("Files and checksums", meta, ["sha256", "source", "license", "card_format"],
                 note="sha256 is of dataset.safetensors; upstream files carry their own."),
    ]
    return [s for s in sections if s["rows"]]


def _point_row(p: ReferencePoint, used: bool, tables: dict[str, str], page: str) -> dict[str, Any]:
    size = f"{p.n_learners} × {p.n_episodes}" if p.n_learners and p.n_episodes else "—"
    kind = "random agent" if p.kind == "random" else f"RL ({p.algorithm.upper() or 'RL'})"
    return {"kind": kind, "origin": p.origin, "score": f"{_num(p.mean)}" + (f" ± {_num(p.std)}" if p.std is not None else ""),
            "size": size, "source": p.source, "used": used, "href": _source_href(p.source, tables, page)}


def _source_href(source: str, tables: dict[str, str], page: str) -> str | None:
    """The tables page a reference point was read from (``eval/results/table4.json: ...``), where the site has it."""
    stem = PurePosixPath(source.split(":", 1)[0]).stem
    return _relative(tables[stem], page) if stem in tables else None


# ---------------------------------------------------------------------------------------------- pages
def _commands(name: str, meta: dict[str, Any], body: str) -> list[dict[str, str]]:
    """Pull, evaluate and cite: the card's own ``distillhub eval`` line where its body has one."""
    short = name.split("@", 1)[0]
    evals = [ln.strip() for ln in body.splitlines() if ln.strip().startswith("distillhub eval ")]
    ev = next((e for e in evals if short in e or short.split("/", 1)[-1] in e), None)
    if ev is not None:
        parts = ev.split()
        parts[2] = name  # the exact (qualified, maybe pinned) name
        ev = " ".join(parts)
    else:
        ev = f"distillhub eval {name} --dist lambda"
    return [{"id": "pull", "label": "Pull", "text": f"distillhub pull {name}"},
            {"id": "eval", "label": "Evaluate", "text": ev},
            {"id": "cite", "label": "Cite (BibTeX)", "text": str(meta.get("citation", "")).strip()}]


def _dataset_context(ds: DatasetView, v: Version, cat: Catalogue, page: str, assets: dict[str, str]) -> dict[str, Any]:
    meta = v.meta
    pinned = f"{ds.name}@{v.revision}"
    name = ds.name if v.current and page == ds.page else pinned
    task_name = str(meta.get("task", {}).get("name") or ds.task)
    rows = []
    for r in meta.get("results") or []:
        if not isinstance(r, dict):
            continue
        n = normalise(task_name, r.get("mean") if isinstance(r.get("mean"), (int, float)) else None)
        rows.append({"distribution": str(r.get("distribution", "?")),
                     "size": f"{r.get('n_learners', '?')} × {r.get('n_episodes', '?')}",
                     "mean": _num(r.get("mean")), "std": _num(r.get("std")), "iqm": _num(r.get("iqm")),
                     "ci": f"[{_num(r.get('ci_low'))}, {_num(r.get('ci_high'))}]", "seed": str(r.get("seed", "—")),
                     "normalised": _num(n.value), "normalised_title": n.label})
    refs = ds.references
    pair = refs.pair()
    tables = {t.name: t.page for t in cat.tables}
    points = [_point_row(p, pair is not None and p in pair, tables, page) for p in refs.points]
    norm = normalise(task_name, None)
    studies = []
    for s in ds.fidelity if v.current else []:
        shown = [r for r in s.rows if r.get("metric") in ("spearman", "kendall", "regret_at_1_pct")]
        studies.append({"name": s.name, "href": _relative(s.page, page) if any(t.name == s.name for t in cat.tables) else None,
                        "n_archs": s.n_archs,
                        "rows": [{"proxy": r.get("proxy"), "metric": r.get("metric"), "value": _num(r.get("value"), 2),
                                  "ci": f"[{_num(r.get('ci_low'), 2)}, {_num(r.get('ci_high'), 2)}]"} for r in shown]})
    fidelity_block = meta.get("fidelity") if isinstance(meta.get("fidelity"), dict) else None
    return {
        "title": name, "name": name, "ds": ds, "version": v, "meta": meta, "task": task_name,
        "description": _markdown(str(meta["description"]), inline=True) if meta.get("description") else "",
        "family": ds.family, "family_href": f"{_relative('index.html', page)}?family={href(ds.family)}" if ds.family else None,
        "task_href": f"{_relative('index.html', page)}?task={href(task_name)}",
        "tags": [(t, f"{_relative('index.html', page)}?tag={href(str(t))}") for t in meta.get("tags") or []],
        "commands": _commands(name, meta, ds.entry.card.body if v.current else ""),
        "preview": assets.get("preview"), "curves": assets.get("curves"), "curves_note": assets.get("curves_note", ""),
        "results": rows, "points": points, "pair": pair, "norm_reason": norm.reason if pair is None else "",
        "formula": FORMULA, "studies": studies, "fidelity_block": _flatten(fidelity_block) if fidelity_block else [],
        "sections": _sections(meta),
        "versions": [{"revision": x.revision, "version": x.version, "current": x.current,
                      "href": _relative(x.page, page) if len(ds.versions) > 1 else None,
                      "here": x.revision == v.revision} for x in ds.versions],
        "latest_href": _relative(ds.page, page),
        "status": ds.status if v.current else ("cached" if v.folder is not None else "not cached"),
        "size": _size(ds.size) if v.current else "—", "size_note": ds.size_note if v.current else "",
    }


def _copy(src: Path, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dest)


def _assets(ds: DatasetView, v: Version, out: Path, warnings: list[str]) -> dict[str, str]:
    """Copy (or draw) the dataset version's pictures into its asset folder; their links from its page."""
    folder_name = f"{ds.short}@{v.revision}" if not v.current else ds.short
    base = out / "datasets" / ds.namespace / folder_name
    links: dict[str, str] = {}
    if v.folder is not None and (v.folder / PREVIEW_FILE).is_file():
        _copy(v.folder / PREVIEW_FILE, base / PREVIEW_FILE)
        links["preview"] = href(f"{folder_name}/{PREVIEW_FILE}")
    curves = ds.curves if v.current else None
    if curves is not None and curves.suffix == ".png":
        _copy(curves, base / "curves.png")
        links["curves"] = href(f"{folder_name}/curves.png")
    elif curves is not None:  # a run folder with curves.csv but no picture: draw it with the project's plotting
        try:
            from distillhub.plots import curves_figure, save_figure

            base.mkdir(parents=True, exist_ok=True)
            save_figure(curves_figure([curves.parent], title=f"{ds.name}: training curves"), base / "curves.png")
            links["curves"] = href(f"{folder_name}/curves.png")
        except (RunNotFoundError, OutputPathError) as exc:
            warnings.append(f"{ds.name}: its run's curves cannot be drawn ({one_line(str(exc))})")
            links["curves_note"] = f"The run folder {curves.parent.name} has curves that cannot be drawn."
    return links


def _index_rows(cat: Catalogue) -> list[dict[str, Any]]:
    rows = []
    for ds in cat.datasets:
        m = ds.meta
        study = next((s.one_step for s in ds.fidelity if s.one_step), None)
        result = ds.result
        rows.append({
            "name": ds.name, "href": href(ds.page), "version": ds.entry.version, "task": ds.task, "family": ds.family,
            "k": m["k"], "level": m["encoder"].get("level", 0), "namespace": ds.namespace, "source": ds.entry.source["kind"],
            "size": _size(ds.size), "size_sort": ds.size if ds.size is not None else "",
            "size_title": ds.size_note, "score": _score(result), "score_sort": result["mean"] if result else "",
            "score_title": (f"{result.get('distribution')}: {result.get('n_learners')} learners × "
                            f"{result.get('n_episodes')} episodes" if result else "no result recorded in the card"),
            "normalised": _num(ds.normalised.value), "normalised_sort": ds.normalised.value if ds.normalised.value is not None else "",
            "normalised_title": ds.normalised.label,
            "fidelity": _num(study["value"], 2) if study else "—", "fidelity_sort": study["value"] if study else "",
            "fidelity_title": f"Spearman rho of the one-step score over {study.get('n_archs')} architectures" if study
            else "no fidelity study of this dataset",
            "cached": ds.status, "tags": [str(t) for t in m.get("tags") or []],
            "text": " ".join([ds.name, ds.task, ds.family, str(m.get("description") or ""), *map(str, m.get("tags") or []),
                              str(m["task"].get("env_id"))]).lower(),
        })
    return rows


def _filters(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    def options(key: str) -> list[str]:
        values = {str(v) for r in rows for v in (r[key] if isinstance(r[key], list) else [r[key]]) if v not in ("", None)}
        return sorted(values, key=lambda s: (len(s), s) if key == "k" else (0, s))

    return [{"key": k, "label": label, "options": options(k)}
            for k, label in (("task", "Task"), ("family", "Family"), ("k", "k"), ("namespace", "Namespace"), ("tags", "Tag"))]


def _catalogue_json(rows: list[dict[str, Any]]) -> str:
    keep = ("name", "version", "task", "family", "k", "level", "namespace", "source", "size_sort", "score_sort",
            "normalised_sort", "normalised_title", "fidelity_sort", "cached", "tags", "href")
    rename = {"size_sort": "bytes", "score_sort": "score", "normalised_sort": "normalised",
              "normalised_title": "reference", "fidelity_sort": "fidelity_spearman", "level": "encoder_level", "href": "page"}
    data = [{rename.get(k, k): (None if r[k] == "" else r[k]) for k in keep} for r in rows]
    return json.dumps({"format": 1, "datasets": data}, indent=1) + "\n"


def _table_context(t: ResultsTable, out: Path) -> dict[str, Any]:
    body = "\n".join(ln for ln in t.markdown.splitlines() if not ln.startswith("# ")) if t.markdown.startswith("# ") \
        else t.markdown
    links = {}
    for ext, path in t.files.items():
        _copy(path, out / "tables" / path.name)
        links[ext] = href(path.name)
    return {"title": t.title, "table": t, "html": _markdown(body), "links": links}


def render_site(cat: Catalogue, out: Path) -> SiteReport:
    """Write the site of ``cat`` into the (empty) folder ``out``."""
    env = _environment()
    warnings = list(cat.warnings)
    common = {"dh_version": _version(), "n_cards": len(cat.datasets) + len(cat.broken)}
    pages: dict[str, str] = {}

    static = resources.files("distillhub.site").joinpath("static")
    for item in static.iterdir():
        if item.is_file() and not item.name.startswith("."):
            (out / "static").mkdir(parents=True, exist_ok=True)
            (out / "static" / item.name).write_bytes(item.read_bytes())

    rows = _index_rows(cat)
    pages["index.html"] = env.get_template("index.html").render(
        root="", title="Datasets", rows=rows, filters=_filters(rows), broken=cat.broken, formula=FORMULA,
        index=str(cat.index), **common)

    for ds in cat.datasets:
        for v in ds.versions:
            assets = _assets(ds, v, out, warnings)  # the pages of one dataset share a folder, so the same links
            # the latest (the index's version) at datasets/NS/NAME.html; a pinned page per version where the
            # machine knows several (datasets/NS/NAME@REVISION.html)
            for page in ([ds.page] if v.current else []) + ([v.page] if len(ds.versions) > 1 else []):
                pages[page] = env.get_template("dataset.html").render(
                    root="../../", **_dataset_context(ds, v, cat, page, assets), **common)

    tables = [_table_context(t, out) for t in cat.tables]
    pages["tables/index.html"] = env.get_template("tables.html").render(
        root="../", title="Results tables", tables=tables, note=cat.results_note,
        results=str(cat.results_dir) if cat.results_dir else None, **common)
    for t in tables:
        pages[t["table"].page] = env.get_template("table.html").render(root="../", **t, **common)

    for rel, text in pages.items():
        path = out / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    (out / "catalogue.json").write_text(_catalogue_json(rows), encoding="utf-8")
    (out / ".nojekyll").write_text("")  # GitHub Pages: serve the folder as it is
    (out / MARKER).write_text(f"distillhub {_version()} site\n")
    files = [p for p in out.rglob("*") if p.is_file()]
    return SiteReport(out, len(cat.datasets), len(cat.broken), len(cat.tables), len(pages), len(files),
                      sum(p.stat().st_size for p in files), warnings=warnings)


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"-o {out} is a file; name a folder for the site (it is created)", path=str(out))
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise OutputExistsError(f"-o {out} is a folder that holds files and no earlier site ({MARKER}); name an empty "
                                "or new folder, so nothing of yours is replaced", path=str(out))
    parent = next((q for q in out.absolute().parents if q.exists()), None)
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write the site to {out}: {parent} is not writable", path=str(out))


def build_site(out: str | os.PathLike, *, index: str | os.PathLike | None = None,
               results: str | os.PathLike | None = None) -> SiteReport:
    """Build the catalogue site into the folder ``out`` (created; an earlier site there is replaced whole).

    ``index``: the cards folder (default: the registry's index); ``results``: the committed results tables
    (default ``eval/results`` where it exists; a missing folder is said on the tables page). A malformed card
    is listed as broken, with its error, in ``warnings``; it does not stop the build."""
    start = time.perf_counter()
    given = Path(out)
    dest = Path(os.path.abspath(given))  # `-o .` names the folder itself, which is replaced like any other
    _check_out(dest)
    cat = collect_catalogue(index=Path(index) if index is not None else None,
                            results=Path(results) if results is not None else None)
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}.building-", dir=dest.parent))
    except OSError as exc:
        raise OutputPathError(f"cannot write the site to {dest}: {exc.strerror or exc}", path=str(dest)) from None
    old = staging.with_name(staging.name.replace(".building-", ".old-"))
    try:
        report = render_site(cat, staging)
        os.chmod(staging, 0o755)
        if dest.exists():
            os.replace(dest, old)
        os.replace(staging, dest)
    except DistillhubError:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputPathError(f"cannot write the site to {dest}: {exc.strerror or exc}", path=str(dest)) from None
    finally:
        shutil.rmtree(old, ignore_errors=True)
    report.out = given
    report.seconds = time.perf_counter() - start
    return report
