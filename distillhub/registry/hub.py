"""Registry operations: list, search, show, pull, verify, rm, push (library first, CLI on top)."""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

from distillhub.card import parse_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset, file_problem, sha256_file
from distillhub.errors import ChecksumError, DatasetNotFoundError, DistillhubError, InvalidDatasetError
from distillhub.registry import cache
from distillhub.registry.index import IndexEntry, load_index, parse_ref, resolve
from distillhub.registry.legacy import import_legacy
from distillhub.registry.sources import (
    copy_verified,
    fetch_url,
    hf_download,
    hf_endpoint,
    mirror_dir,
    offline,
    parse_hf,
)

__all__ = ["cached_path", "list_datasets", "pull", "push", "remove", "search", "show", "verify"]


def _lambda_score(meta: dict[str, Any]) -> str:
    r = next((r for r in meta.get("results") or [] if r.get("distribution") == "lambda"), None)
    return f"{r['mean']:.1f} ± {r['std']:.1f}" if r else ""


def cached_path(entry: IndexEntry, revision: str | None = None) -> Path | None:
    path = cache.entry_dir(entry.name, revision or entry.revision)
    if entry.source["kind"] == "bundled":
        from distillhub.registry import bundled_path

        return bundled_path(entry.source["path"])
    return path if (path / TENSORS_FILE).is_file() else None


def list_datasets(*, task: str | None = None, k: int | None = None, namespace: str | None = None,
                  tag: str | None = None) -> pd.DataFrame:
    """The index as a table, filtered by task name, k, namespace or tag."""
    rows = []
    for name, e in sorted(load_index().items()):
        m = e.card.meta
        if task and m["task"].get("name") != task:
            continue
        if k is not None and m["k"] != k:
            continue
        if namespace and name.split("/", 1)[0] != namespace:
            continue
        if tag and tag not in (m.get("tags") or []):
            continue
        rows.append({"name": name, "task": m["task"].get("name"), "k": m["k"], "encoder_level": m["encoder"].get("level", 0),
                     "source": e.source["kind"], "cached": cached_path(e) is not None, "lambda": _lambda_score(m),
                     "tags": ",".join(m.get("tags") or [])})
    return pd.DataFrame(rows, columns=["name", "task", "k", "encoder_level", "source", "cached", "lambda", "tags"])


def search(text: str) -> pd.DataFrame:
    """Entries whose name, task, description or tags contain ``text`` (case-insensitive)."""
    needle = text.lower()
    hits = []
    for name, e in load_index().items():
        m = e.card.meta
        hay = " ".join([name, str(m["task"].get("name")), str(m["task"].get("env_id")), m.get("description") or "",
                        " ".join(m.get("tags") or [])]).lower()
        if needle in hay:
            hits.append(name)
    full = list_datasets()
    return full[full["name"].isin(hits)].reset_index(drop=True)


def show(name: str) -> dict[str, Any]:
    """The card of a registered (or cached, or ``hf://``) dataset: ``{"meta", "body", "cached_path"}``."""
    ref, rev = parse_ref(name)
    entry = resolve(ref)
    _check_revision(entry, rev, name)
    path = cached_path(entry, rev)
    return {"meta": entry.card.meta, "body": entry.card.body, "cached_path": str(path) if path else None,
            "card_path": str(entry.path)}


# ---------------------------------------------------------------------------------------------- pull
def pull(name: str, *, mirror: str | os.PathLike | None = None, progress: bool = True, force: bool = False) -> Dataset:
    """Resolve, download, verify, convert (legacy sources) and cache a dataset; return it loaded.

    A cached entry is used without touching the network (unless ``force``); ``name@rev`` pins a
    version (or an hf commit); ``hf://org/repo@rev`` pulls a repo that is not in the index.
    """
    if name.startswith("hf://"):
        return _pull_hf_direct(name, progress=progress, force=force)
    ref, rev = parse_ref(name)
    entry = resolve(ref)
    src = entry.source
    if src["kind"] != "hf":
        _check_revision(entry, rev, name)
    revision = rev or entry.revision
    if src["kind"] == "bundled":
        return Dataset.load(cached_path(entry))
    dest = cache.entry_dir(entry.name, revision)
    pin = entry.card.meta["sha256"]
    with cache.entry_lock(entry.name):  # concurrent pulls of one name take turns; the later ones find the entry
        if (dest / TENSORS_FILE).is_file() and not force:
            return _load_cached(dest, pin, entry.name)
        mirror_path = mirror_dir(mirror)
        with cache.staging(entry.name) as tmp:
            cache.clean_stale_staging(entry.name, held=True, keep=tmp)
            art = tmp / "artifact"
            art.mkdir()
            record: dict[str, Any] = {"name": entry.name, "revision": revision, "source": src["kind"],
                                      "pulled_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
            if src["kind"] == "legacy":
                ds = _pull_legacy(entry, tmp, mirror_path, progress)
                ds.save(art)
                if ds.card.meta["sha256"] != pin:
                    raise ChecksumError(f"{entry.name} (converted {TENSORS_FILE})", pin, ds.card.meta["sha256"])
            elif src["kind"] == "https":
                for f in src["files"]:
                    fetch_url(f["url"], art / _artifact_name(f), f["sha256"], size=f.get("bytes"), mirror=mirror_path,
                              progress=progress)
            elif src["kind"] == "folder":
                folder = Path(src["path"]).expanduser()
                if not folder.is_absolute():
                    folder = (entry.path.parent / folder).resolve()
                copy_verified(folder / TENSORS_FILE, art / TENSORS_FILE, pin)
                copy_verified(folder / CARD_FILE, art / CARD_FILE, None)
            elif src["kind"] == "hf":
                commit = _download_hf_artifact(src["repo"], revision, art, pin, progress)
                record["commit"] = commit
            _check_artifact(art, pin, entry.name)
            Dataset.load(art)  # validates tensors against the card before anything is cached
            cache.install(art, dest, record)
        return Dataset.load(dest)


def _check_revision(entry: IndexEntry, rev: str | None, name: str) -> None:
    """``name@rev`` must name the index's version (or pinned hf revision), or a revision in the cache."""
    if rev is None or rev in (entry.version, entry.revision):
        return
    if entry.source["kind"] == "hf" and (cache.entry_dir(entry.name, rev) / TENSORS_FILE).is_file():
        return
    pinned = f"version {entry.version}" + (f" (revision {entry.revision})" if entry.revision != entry.version else "")
    raise DatasetNotFoundError(f"{entry.name} has {pinned} in the index, not `{rev}`; "
                               f"use {entry.name} or {entry.name}@{entry.version}", name=name)


def _load_cached(dest: Path, pin: str | None, label: str) -> Dataset:
    """A cached entry, checked against the index's pin: the entry's own card could have been rewritten with it."""
    problem = file_problem(dest / TENSORS_FILE)
    if problem is None and pin is not None:
        actual = sha256_file(dest / TENSORS_FILE)
        if actual != pin:
            raise ChecksumError(str(dest / TENSORS_FILE), pin, actual, message=(
                f"the cached copy of {label} ({dest / TENSORS_FILE}) has sha256 {actual}, but the index pins "
                f"{pin}: it was changed after it was pulled; `distillhub pull --force {label}` fetches it again"))
    return Dataset.load(dest)


def _artifact_name(f: dict[str, Any]) -> str:
    return {"tensors": TENSORS_FILE, "card": CARD_FILE}.get(f["role"], Path(f["url"]).name)


def _check_artifact(folder: Path, sha: str, label: str) -> None:
    actual = sha256_file(folder / TENSORS_FILE)
    if actual != sha:
        raise ChecksumError(f"{label} ({TENSORS_FILE})", sha, actual)


def _pull_legacy(entry: IndexEntry, tmp: Path, mirror: Path | None, progress: bool) -> Dataset:
    files = {}
    for f in entry.source["files"]:
        dest = tmp / f"{f['role']}-{Path(f['url']).name}"
        fetch_url(f["url"], dest, f["sha256"], size=f.get("bytes"), mirror=mirror, progress=progress)
        files[f["role"]] = dest
    if "distiller" not in files:
        raise InvalidDatasetError(f"{entry.path}: a legacy source needs a file with role `distiller`",
                                  field="source.files")
    meta = entry.card.meta
    ds = import_legacy(files["distiller"], encoder=files.get("encoder"), name=entry.name,
                       task=meta["task"].get("name"))
    # the index card is the dataset's card; the conversion is recorded in its provenance
    card = entry.card.copy()
    card.meta.pop("source", None)
    from distillhub import __version__

    card.meta["provenance"] = dict(card.meta["provenance"])
    card.meta["provenance"]["conversion"] = {
        "by": f"distillhub {__version__} pull", "from": [{k: f[k] for k in ("role", "url", "sha256")} for f in entry.source["files"]],
        "loader": "torch.load(weights_only=True)",
    }
    ds.card = card
    return ds


def _download_hf_artifact(repo: str, revision: str | None, art: Path, sha: str | None, progress: bool) -> str | None:
    _, commit = hf_download(repo, TENSORS_FILE, art / TENSORS_FILE, sha, revision=revision, progress=progress)
    hf_download(repo, CARD_FILE, art / CARD_FILE, None, revision=commit or revision, progress=progress)
    from distillhub.plots import PREVIEW_FILE

    if f"]({PREVIEW_FILE})" in (art / CARD_FILE).read_text(encoding="utf-8", errors="replace"):  # the card embeds it
        try:
            hf_download(repo, PREVIEW_FILE, art / PREVIEW_FILE, None, revision=commit or revision, progress=False)
        except DatasetNotFoundError:  # a card linking a picture its repo lacks: the data still pulls
            pass
    return commit


def _pull_hf_direct(ref: str, *, progress: bool, force: bool) -> Dataset:
    repo, rev = parse_hf(ref)
    name = f"hf/{repo.replace('/', '--')}"
    with cache.entry_lock(name):
        if rev is not None:
            dest = cache.entry_dir(name, rev)
            if (dest / TENSORS_FILE).is_file() and not force:
                return Dataset.load(dest)  # no index pin: a commit of the repo, checked against its own card
        with cache.staging(name) as tmp:
            cache.clean_stale_staging(name, held=True, keep=tmp)
            art = tmp / "artifact"
            art.mkdir()
            commit = _download_hf_artifact(repo, rev, art, None, progress)
            card = parse_card((art / CARD_FILE).read_text(encoding="utf-8"), source=f"hf://{repo}/{CARD_FILE}")
            if card.meta.get("sha256"):
                _check_artifact(art, card.meta["sha256"], f"hf://{repo}@{commit or rev}")
            Dataset.load(art)
            dest = cache.entry_dir(name, commit or rev or "main")
            cache.install(art, dest, {"name": f"hf://{repo}", "revision": commit or rev, "source": "hf"})
        return Dataset.load(dest)


# ---------------------------------------------------------------------------------------------- verify / rm
def verify(names: list[str] | None = None) -> pd.DataFrame:
    """Re-hash cached datasets (all, or those named) against the index's pins (an entry's own card
    for ``hf://`` repos outside the index). Staging folders left by killed pulls are removed first;
    the result's ``attrs["stale_staging"]`` lists them."""
    index = load_index()
    stale = cache.clean_stale_staging()
    entries = cache.cached_entries()
    rows = []
    if names:
        wanted = []
        for n in names:
            ref, rev = parse_ref(n)
            e = resolve(ref, index)
            _check_revision(e, rev, n)
            if e.source["kind"] == "bundled":  # bundled datasets live in the package, not the cache: verify in place
                p = cached_path(e)
                actual = sha256_file(p / TENSORS_FILE)
                rows.append({"name": e.name, "revision": e.version, "ok": actual == e.card.meta["sha256"],
                             "expected": e.card.meta["sha256"], "actual": actual, "path": str(p)})
                continue
            hits = [p for p in entries if p.parent == cache.entry_dir(e.name, rev or e.revision).parent
                    and (rev is None or p.name == cache.entry_dir(e.name, rev).name)]
            if not hits:
                raise DatasetNotFoundError(f"{e.name} is not cached; `distillhub pull {e.name}` first", name=n)
            wanted += hits
        entries = wanted
    for p in entries:
        name = f"{p.parent.parent.name}/{p.parent.name}"  # from the path: the entry's own record could be edited
        idx = index.get(name)
        expected, actual, ok = None, None, False
        problem = file_problem(p / TENSORS_FILE)
        try:
            if problem is not None:
                raise DistillhubError(f"{TENSORS_FILE} {problem}")
            if idx is not None:
                expected = idx.card.meta["sha256"]
            else:
                card = parse_card((p / CARD_FILE).read_text(encoding="utf-8"), source=str(p / CARD_FILE))
                expected = card.meta.get("sha256")
            actual = sha256_file(p / TENSORS_FILE)
            ok = expected == actual
        except (DistillhubError, OSError, UnicodeDecodeError) as exc:
            actual = f"unreadable: {exc}"
        rows.append({"name": idx.name if idx is not None else cache.read_meta(p).get("name", name), "revision": p.name,
                     "ok": ok, "expected": expected, "actual": actual, "path": str(p)})
    df = pd.DataFrame(rows, columns=["name", "revision", "ok", "expected", "actual", "path"])
    df.attrs["stale_staging"] = [str(p) for p in stale]
    return df


def remove(name: str) -> list[Path]:
    """Delete a dataset's cached revisions (all, or the pinned one), and its stale staging."""
    ref, rev = parse_ref(name)
    if ref.startswith("hf://"):
        repo, rev = parse_hf(name)
        key = f"hf/{repo.replace('/', '--')}"
    else:
        key = resolve(ref).name
    base = cache.entry_dir(key, "x").parent
    with cache.entry_lock(key):
        cache.clean_stale_staging(key, held=True)
        targets = [p for p in sorted(base.glob("*")) if p.is_dir() and (rev is None or p.name == rev)] \
            if base.is_dir() else []
        if not targets:
            raise DatasetNotFoundError(f"{name} is not cached", name=name)
        for p in targets:
            shutil.rmtree(p)
    return targets


# ---------------------------------------------------------------------------------------------- push
def push(path: str | os.PathLike, to: str, *, token: str | None = None, message: str | None = None,
         private: bool = False) -> tuple[str, str]:
    """Publish a dataset folder to a Hugging Face dataset repo; returns (repo, pinned commit)."""
    if not to.startswith("hf://"):
        raise DistillhubError(f"--to must be hf://org/repo, got `{to}`")
    repo, _ = parse_hf(to)
    folder = Path(path)
    ds = Dataset.load(folder)  # only valid artifacts are published
    if offline():
        raise DistillhubError("cannot push while offline (HF_HUB_OFFLINE is set)")
    try:
        from huggingface_hub import HfApi
    except ImportError:
        raise DistillhubError('push needs huggingface_hub: pip install "distillhub[hub]"') from None
    api = HfApi(endpoint=hf_endpoint(), token=token)
    with tempfile.TemporaryDirectory(prefix="distillhub-push-") as tmp_name:  # upload exactly the artifact's two files
        tmp = Path(tmp_name)
        shutil.copy(folder / TENSORS_FILE, tmp / TENSORS_FILE)
        shutil.copy(folder / CARD_FILE, tmp / CARD_FILE)
        from distillhub.plots import add_preview

        add_preview(ds, folder, tmp)  # and preview.png, which the card embeds so the Hub page shows the data
        try:
            api.create_repo(repo_id=repo, repo_type="dataset", exist_ok=True, private=private)
            info = api.upload_folder(folder_path=str(tmp), repo_id=repo, repo_type="dataset",
                                     commit_message=message or f"distillhub push {ds.name}")
        except Exception as exc:  # noqa: BLE001 - one clear line for any client failure
            from distillhub.registry.sources import _hf_error

            raise _hf_error(exc, repo, None, TENSORS_FILE) from None
    return repo, info.oid
