"""Registry operations: list, search, show, pull, verify, rm, push (library first, CLI on top).

Every name goes to its source (``distillhub.registry.sources``) and every operation asks the source
the same questions, whatever its kind. pandas and ``distillhub.dataset`` (torch) are imported
inside the functions that use them, so that importing this module imports neither.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from distillhub.card import parse_card
from distillhub.errors import (
    ChecksumError,
    DatasetNotFoundError,
    DistillhubError,
    InvalidDatasetError,
    InvalidNameError,
    path_kind,
)
from distillhub.registry import cache
from distillhub.registry.index import IndexEntry, load_index, resolve
from distillhub.registry.names import parse_dataset_ref
from distillhub.registry.sources import HfRepoSource, Source, mirror_dir, offline, source_for
from distillhub.registry.sources.hf import hf_endpoint, hf_error, parse_hf

if TYPE_CHECKING:
    import pandas as pd

    from distillhub.dataset import Dataset

__all__ = ["cached_path", "dataset_tags", "fidelity_spearman", "list_datasets", "open_source", "pull", "push", "remove", "search", "show", "verify"]


def dataset_tags(meta: dict[str, Any]) -> list[str]:
    """A card's tags, with its task's family (``atari``, ``mujoco``, ``cartpole``) and name always among them:
    ``list --tag atari`` finds every Atari set whatever its card lists."""
    tags = [str(t) for t in meta.get("tags") or []]
    task = meta.get("task") or {}
    for derived in (task.get("family"), task.get("name")):
        if isinstance(derived, str) and derived and derived not in tags:
            tags.append(derived)
    return tags


def _lambda_score(meta: dict[str, Any]) -> str:
    r = next((r for r in meta.get("results") or [] if r.get("distribution") == "lambda"), None)
    return f"{r['mean']:.1f} ± {r['std']:.1f}" if r else ""


def open_source(name: str, index: dict[str, IndexEntry] | None = None) -> tuple[Source, str | None]:
    """The source of a registered name (``name@rev`` too) or of an ``hf://org/repo@rev`` reference,
    and the revision the name pins (None: the index's, or for ``hf://`` the repo's current one)."""
    ref = parse_dataset_ref(name)
    if ref.hf:
        return HfRepoSource(ref.repo), ref.revision
    return source_for(resolve(ref.name, index)), ref.revision


def cached_path(entry: IndexEntry, revision: str | None = None) -> Path | None:
    """Where the dataset of ``entry`` (at ``revision``, default the index's) already lives, or None."""
    return source_for(entry).cached(revision)


def fidelity_spearman(meta: dict[str, Any]) -> float | None:
    """The one-step score's Spearman rho against RL training from a card's ``fidelity`` block (a fidelity study of
    the dataset, :func:`distillhub.fidelity.fidelity_card_block`): against the return at the budget, or, where the
    study found that too noisy to rank and the learning-curve area worth it, against the area; None for a card
    without one or without a value worth ranking by."""
    block = meta.get("fidelity")
    if not isinstance(block, dict):
        return None
    found = block.get("ground_truth")
    gt: dict[str, Any] = found if isinstance(found, dict) else {}

    def number(v: Any) -> float | None:
        return None if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) else float(v)

    if gt.get("trusted") is False:  # the return at the budget is noise: the curve area's rho, where that ranks
        ceiling, least = number(gt.get("noise_ceiling_auc")), number(gt.get("min_ceiling"))
        worth = ceiling is not None and ceiling >= (least if least is not None else 0.8)
        return number(block.get("spearman_auc")) if worth else None
    rho = block.get("spearman")
    return number(rho.get("value")) if isinstance(rho, dict) else None


def list_datasets(*, task: str | None = None, k: int | None = None, namespace: str | None = None,
                  tag: str | None = None, min_fidelity: float | None = None) -> pd.DataFrame:
    """The index as a table, filtered by task name, k, namespace, tag or a least fidelity (the one-step score's
    Spearman rho against RL training in the card's ``fidelity`` block: cards without one are left out)."""
    import pandas as pd

    rows = []
    for name, e in sorted(load_index().items()):
        m = e.card.meta
        if task and m["task"].get("name") != task:
            continue
        if k is not None and m["k"] != k:
            continue
        if namespace and name.split("/", 1)[0] != namespace:
            continue
        if tag and tag not in dataset_tags(m):
            continue
        rho = fidelity_spearman(m)
        if min_fidelity is not None and (rho is None or rho < min_fidelity):
            continue
        rows.append({"name": name, "task": m["task"].get("name"), "k": m["k"], "encoder_level": m["encoder"].get("level", 0),
                     "source": e.source["kind"], "cached": cached_path(e) is not None, "lambda": _lambda_score(m),
                     "fidelity": rho, "tags": ",".join(dataset_tags(m))})
    return pd.DataFrame(rows, columns=["name", "task", "k", "encoder_level", "source", "cached", "lambda", "fidelity",
                                       "tags"])


def search(text: str) -> pd.DataFrame:
    """Entries whose name, task, description or tags contain ``text`` (case-insensitive)."""
    needle = text.lower()
    hits = []
    for name, e in load_index().items():
        m = e.card.meta
        hay = " ".join([name, str(m["task"].get("name")), str(m["task"].get("env_id")), m.get("description") or "",
                        " ".join(dataset_tags(m))]).lower()
        if needle in hay:
            hits.append(name)
    full = list_datasets()
    return full[full["name"].isin(hits)].reset_index(drop=True)


def show(name: str) -> dict[str, Any]:
    """The card of a registered dataset: ``{"meta", "body", "cached_path", "card_path"}``."""
    try:
        ref = parse_dataset_ref(name)
    except InvalidNameError:
        from distillhub.artifact import CARD_FILE, TENSORS_FILE

        given = Path(name) if isinstance(name, str) else None
        if given is not None and (path_kind(given / TENSORS_FILE) == "a file" or path_kind(given / CARD_FILE) == "a file"
                                  or (given.suffix == ".pt" and path_kind(given) == "a file")):
            folder = path_kind(given) == "a folder"
            raise InvalidNameError(f"`{name}` is no dataset name but a dataset {'folder' if folder else 'file'}: show "
                                   f"prints a registered dataset's card; `distillhub show {name} --plot` draws it"
                                   + (f", and its card is {given / CARD_FILE}" if folder else ""), name=name) from None
        raise
    if ref.hf:
        raise InvalidNameError(f"show takes a registered name; `{name}` is a Hugging Face repo: `distillhub pull "
                               f"{name}` then `distillhub show` its folder with --plot, or read its card on the Hub",
                               name=name)
    entry = resolve(ref.name)
    source = source_for(entry)
    rev = ref.revision
    source.check_revision(rev, name)
    path = source.cached(rev)
    return {"meta": entry.card.meta, "body": entry.card.body, "cached_path": str(path) if path else None,
            "card_path": str(entry.path)}


# ---------------------------------------------------------------------------------------------- pull
def pull(name: str, *, mirror: str | os.PathLike | None = None, progress: bool = True, force: bool = False) -> Dataset:
    """Resolve, download, verify, convert (legacy sources) and cache a dataset; return it loaded.

    resolve -> cached? -> fetch -> verify -> install: a cached entry is used without touching the
    network (unless ``force``), after a check against the index's pin; ``name@rev`` pins a version
    (or an hf commit); ``hf://org/repo@rev`` pulls a repo that is not in the index.
    """
    from distillhub.dataset import Dataset

    if mirror is not None:  # named, so checked, even where it would go unused (a bundled or cached dataset)
        mirror_dir(mirror)
    source, rev = open_source(name)
    target = source.resolve(rev, name)
    if not source.in_cache:  # bundled: read in place, with no lock, transfer or cache entry
        return Dataset.load(_in_place(source, target.label))
    with cache.entry_lock(source.key):  # concurrent pulls of one name take turns; the later ones find the entry
        found = None if force else source.cached(target.revision)
        if found is not None:
            return _load_cached(found, target.sha256, target.label)
        mirror_path = mirror_dir(mirror)
        with cache.staging(source.key) as tmp:
            cache.clean_stale_staging(source.key, held=True, keep=tmp)
            art = tmp / "artifact"
            art.mkdir()
            target = source.fetch(target, art, scratch=tmp, mirror=mirror_path, progress=progress)
            source.verify(target, art)
            if target.revision is None:
                raise DistillhubError(f"the {source.kind} source fetched {target.label} but named no revision to "
                                      "cache it under; its fetch must return the revision it got")
            record = {"name": target.name, "revision": target.revision, "source": source.kind,
                      "pulled_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), **target.record}
            dest = cache.install(art, cache.entry_dir(source.key, target.revision), record)
        return Dataset.load(dest)


def _in_place(source: Source, label: str) -> Path:
    """The folder a source read in place (bundled) holds its artifact in; a broken installation is named."""
    path = source.cached()
    if path is None:
        raise DatasetNotFoundError(f"{label} is bundled with distillhub, but its files are missing from this "
                                   "installation; reinstall distillhub", name=label)
    return path


def _load_cached(dest: Path, pin: str | None, label: str) -> Dataset:
    """A cached entry, checked against the index's pin: the entry's own card could have been rewritten with it."""
    from distillhub.artifact import TENSORS_FILE, file_problem, sha256_file
    from distillhub.dataset import Dataset

    problem = file_problem(dest / TENSORS_FILE)
    if problem is None and pin is not None:
        actual = sha256_file(dest / TENSORS_FILE)
        if actual != pin:
            raise ChecksumError(str(dest / TENSORS_FILE), pin, actual, message=(
                f"the cached copy of {label} ({dest / TENSORS_FILE}) has sha256 {actual}, but the index pins "
                f"{pin}: it was changed after it was pulled; `distillhub pull --force {label}` fetches it again"))
    try:
        return Dataset.load(dest)
    except InvalidDatasetError as exc:  # a cache entry broken since it was pulled (its card lost, a file swapped)
        raise InvalidDatasetError(f"the cached copy of {label} is broken ({exc}); `distillhub pull --force {label}` "
                                  "fetches it again", field=exc.field) from None


# ---------------------------------------------------------------------------------------------- verify / rm
def verify(names: list[str] | None = None) -> pd.DataFrame:
    """Re-hash cached datasets (all, or those named) against the index's pins (an entry's own card
    for ``hf://`` repos outside the index). Staging folders left by killed pulls are removed first;
    the result's ``attrs["stale_staging"]`` lists them.

    Every entry the cache holds is reported, also one that is a symbolic link (``pull`` and ``eval`` use
    it) or something other than a folder; an entry is ok only when its tensors hash to the pin and its
    card is there, readable, and pins the same tensors. Nothing is opened before its type is checked, so a
    FIFO or a device in an entry is reported, never read."""
    import pandas as pd

    from distillhub.artifact import TENSORS_FILE, sha256_file

    if isinstance(names, str) or not (names is None or isinstance(names, (list, tuple))):
        raise InvalidNameError(f"verify takes a list of dataset names (or None: every cached one), got "
                               f"{type(names).__name__} {str(names)[:60]!r}", name=str(names)[:60])
    index = load_index()
    stale = cache.clean_stale_staging()
    entries = cache.cached_entries()
    rows = []
    if names:
        wanted = []
        for n in names:
            ref = parse_dataset_ref(n)
            if ref.hf:
                source, rev = open_source(n, index)
                hits = [p for p in entries if p.parent == cache.entry_dir(source.key, "x").parent
                        and (rev is None or p.name == cache.entry_dir(source.key, rev).name)]
                if not hits:
                    raise DatasetNotFoundError(f"{n} is not cached; `distillhub pull {n}` first", name=n)
                wanted += hits
                continue
            e = resolve(ref.name, index)
            source = source_for(e)
            rev = ref.revision
            source.check_revision(rev, n)
            if not source.in_cache:  # bundled datasets live in the package, not the cache: verify in place
                p = _in_place(source, e.name)
                digest = sha256_file(p / TENSORS_FILE)
                rows.append({"name": e.name, "revision": e.version, "ok": digest == e.card.meta["sha256"],
                             "expected": e.card.meta["sha256"], "actual": digest, "path": str(p)})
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
        expected, actual, ok = _verify_entry(p, idx.card.meta["sha256"] if idx is not None else None)
        rows.append({"name": idx.name if idx is not None else _recorded_name(p, name), "revision": p.name,
                     "ok": ok, "expected": expected, "actual": actual, "path": str(p)})
    df = pd.DataFrame(rows, columns=["name", "revision", "ok", "expected", "actual", "path"])
    df.attrs["stale_staging"] = [str(p) for p in stale]
    return df


def _recorded_name(entry: Path, fallback: str) -> str:
    if not entry.is_dir():
        return fallback
    recorded = cache.read_meta(entry).get("name")
    return recorded if isinstance(recorded, str) and recorded else fallback


def _verify_entry(entry: Path, pin: str | None) -> tuple[str | None, str, bool]:
    """(expected sha256, what was found, ok) for one cache entry; ``pin`` is the index's (None: the entry's
    own card pins its tensors). ``expected`` is None where the entry is broken (what was found says why)."""
    from distillhub.artifact import CARD_FILE, TENSORS_FILE, file_problem, sha256_file
    from distillhub.card import read_card_text

    try:
        if not entry.is_dir():
            raise DistillhubError(f"the entry is {path_kind(entry)}, not a folder")
        for file in (TENSORS_FILE, CARD_FILE):
            problem = file_problem(entry / file)
            if problem is not None:
                raise DistillhubError(f"{file} {problem}")
        card = parse_card(read_card_text(entry / CARD_FILE), source=str(entry / CARD_FILE))
        own = card.meta.get("sha256")
        expected = pin or own
        if not isinstance(expected, str):
            raise DistillhubError(f"{CARD_FILE} pins no sha256 and the index has no card for it")
        actual = sha256_file(entry / TENSORS_FILE)
    except (DistillhubError, OSError) as exc:
        return None, f"unreadable: {exc}", False
    if actual == expected and own not in (None, actual):
        return None, f"unreadable: {CARD_FILE} pins sha256 {own}, not its {TENSORS_FILE} ({actual})", False
    return expected, actual, actual == expected


def remove(name: str) -> list[Path]:
    """Delete a dataset's cached revisions (all, or the pinned one), and its stale staging."""
    source, rev = open_source(name)
    key = source.key
    base = cache.entry_dir(key, "x").parent
    wanted = None if rev is None else cache.entry_dir(key, rev).name
    with cache.entry_lock(key):
        cache.clean_stale_staging(key, held=True)
        targets = [p for p in cache.entries_of(base) if wanted is None or p.name == wanted]
        if not targets:
            raise DatasetNotFoundError(f"{name} is not cached", name=name)
        for p in targets:
            cache.remove_entry(p)
    return targets


# ---------------------------------------------------------------------------------------------- push
def push(path: str | os.PathLike, to: str, *, token: str | None = None, message: str | None = None,
         private: bool = False) -> tuple[str, str]:
    """Publish a dataset folder to a Hugging Face dataset repo; returns (repo, pinned commit)."""
    if not isinstance(to, str) or not to.startswith("hf://"):
        raise InvalidNameError(f"--to must be hf://org/repo, got `{to}`", name=str(to))
    from distillhub.artifact import CARD_FILE, TENSORS_FILE
    from distillhub.dataset import Dataset

    repo, rev = parse_hf(to)
    if rev is not None:
        raise InvalidNameError(f"--to `{to}` pins a revision; a push makes a new one: write hf://{repo}", name=to)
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
            raise hf_error(exc, repo, None, TENSORS_FILE) from None
    return repo, info.oid
