"""``kind: hf`` and ``hf://org/repo[@revision]``: a Hugging Face dataset repository.

Files come through ``huggingface_hub.hf_hub_download`` into huggingface_hub's own cache
(``HF_HUB_CACHE``, by default ``~/.cache/huggingface/hub``), shared with every other tool that uses
it: a pinned commit already there is read without a request, and offline (``HF_HUB_OFFLINE``, read
by huggingface_hub at import into ``huggingface_hub.constants``, or ``DISTILLHUB_OFFLINE``) only that
cache is consulted. From there each file is copied, verified, into the pull's staging folder; the
distillhub cache entry stays self-contained. huggingface_hub draws its own progress bars
(``HF_HUB_DISABLE_PROGRESS_BARS=1`` turns them off).
"""

from __future__ import annotations

import logging
import re
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

from distillhub.constants import HF_ENDPOINT, env
from distillhub.errors import (
    ChecksumError,
    DatasetNotFoundError,
    DistillhubError,
    InvalidDatasetError,
    InvalidNameError,
    SourceUnavailableError,
)
from distillhub.registry.names import HF_SCHEME, parse_dataset_ref
from distillhub.registry.sources.base import CardSource, Target, cache_entry, check_tensors
from distillhub.registry.sources.transfer import copy_verified, offline

__all__ = ["HfRepoSource", "HfSource", "download_artifact", "hf_download", "hf_endpoint", "hf_error", "parse_hf"]

_REV = re.compile(r"^[0-9a-f]{40}$")


def parse_hf(ref: str) -> tuple[str, str | None]:
    """``hf://org/repo[@rev]`` -> (``org/repo``, rev), by the one name parser
    (:func:`distillhub.registry.names.parse_dataset_ref`): ``hf://org/repo@`` or ``hf://a/b/c`` is refused."""
    parsed = parse_dataset_ref(ref, what="Hugging Face reference")
    if not parsed.hf:
        raise InvalidNameError(f"Hugging Face reference `{ref}` must start with {HF_SCHEME}: expected hf://org/repo or "
                               "hf://org/repo@revision", name=ref)
    return parsed.repo, parsed.revision


def hf_endpoint() -> str | None:
    """``HF_ENDPOINT`` as set now (huggingface_hub reads it once, at import), or None for huggingface.co."""
    return env(HF_ENDPOINT)


def hf_error(exc: Exception, repo: str, revision: str | None, filename: str, *, local_only: bool = False) -> Exception:
    """The one-line distillhub error for a huggingface_hub failure on ``hf://repo@revision/filename``."""
    from huggingface_hub import constants
    from huggingface_hub import errors as hf_errors

    where = f"hf://{repo}@{revision or 'main'}/{filename}"
    if isinstance(exc, hf_errors.RepositoryNotFoundError):
        return DatasetNotFoundError(f"Hugging Face dataset repo {repo} not found (or not accessible)", name=repo)
    if isinstance(exc, hf_errors.RevisionNotFoundError):
        return DatasetNotFoundError(f"revision {revision} not found in hf://{repo}", name=f"{repo}@{revision}")
    if isinstance(exc, hf_errors.LocalEntryNotFoundError):  # a subclass of EntryNotFoundError: test it first
        if local_only:
            return SourceUnavailableError(f"offline (HF_HUB_OFFLINE/DISTILLHUB_OFFLINE is set) and {where} is in "
                                          f"neither distillhub's cache nor huggingface_hub's ({constants.HF_HUB_CACHE})")
        return SourceUnavailableError(f"could not reach the Hugging Face Hub ({hf_endpoint() or 'huggingface.co'}) for "
                                      f"{where}: the server is down, unreachable or failing, and the file is not cached")
    if isinstance(exc, hf_errors.EntryNotFoundError):
        return DatasetNotFoundError(f"hf://{repo}@{revision or 'main'} has no file {filename}", name=repo)
    if isinstance(exc, hf_errors.HfHubHTTPError):
        return SourceUnavailableError(f"the Hugging Face Hub refused hf://{repo}: {str(exc).splitlines()[0][:200]}")
    return SourceUnavailableError(f"cannot reach the Hugging Face Hub for hf://{repo}: {exc.__class__.__name__}")


def _too_large(repo: str, revision: str | None, filename: str, size: int, max_bytes: int) -> InvalidDatasetError:
    from distillhub.artifact import CARD_FILE
    from distillhub.limits import format_bytes

    what = "dataset card" if filename == CARD_FILE else "card's picture"
    return InvalidDatasetError(f"hf://{repo}@{revision or 'main'}/{filename} is {format_bytes(size)}, larger than any "
                               f"{what} (at most {format_bytes(max_bytes)}): is it the right repo?",
                               field=filename)


def _hub_file(repo: str, filename: str, revision: str | None, *, local_only: bool, force: bool = False,
              max_bytes: int | None = None) -> Path:
    """``filename`` of the dataset repo in huggingface_hub's cache, downloaded there first if need be.

    With ``max_bytes`` (a card: a few KB, where a repo could hold gigabytes under its name), a file not yet in that
    cache is sized by the Hub's metadata (a HEAD request) and refused above it before any byte is downloaded; the
    file in the cache is checked again (a server that sent no size, or another size than it announced)."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_download, hf_hub_url, try_to_load_from_cache

    hf_logger = logging.getLogger("huggingface_hub")  # its "Retrying in 8s" lines would break the one-line error
    level = hf_logger.level
    hf_logger.setLevel(logging.ERROR)
    try:
        cached = try_to_load_from_cache(repo, filename, revision=revision, repo_type="dataset")
        if max_bytes is not None and not local_only and not isinstance(cached, str):
            url = hf_hub_url(repo, filename, repo_type="dataset", revision=revision, endpoint=hf_endpoint())
            size = get_hf_file_metadata(url, endpoint=hf_endpoint()).size
            if size is not None and size > max_bytes:
                raise _too_large(repo, revision, filename, size, max_bytes)
        local = Path(hf_hub_download(repo_id=repo, filename=filename, repo_type="dataset", revision=revision,
                                     endpoint=hf_endpoint(), local_files_only=local_only, force_download=force))
    except InvalidDatasetError:
        raise
    except Exception as exc:  # noqa: BLE001 - every client failure becomes one clear line
        raise hf_error(exc, repo, revision, filename, local_only=local_only) from None
    finally:
        hf_logger.setLevel(level)
    if max_bytes is not None:
        try:
            size = local.stat().st_size
        except OSError:
            size = 0  # copy_verified names what is wrong with it
        if size > max_bytes:
            raise _too_large(repo, revision, filename, size, max_bytes)
    return local


def hf_download(repo: str, filename: str, dest: Path, sha256: str | None, *, revision: str | None,
                max_bytes: int | None = None) -> str | None:
    """Copy one file of a dataset repo to ``dest`` through huggingface_hub's cache, verifying ``sha256``;
    returns the commit it came from. A file larger than ``max_bytes`` is refused, before it is downloaded
    where the Hub says its size (see :func:`_hub_file`).

    A copy in that cache which fails the check (changed on disk since) is downloaded once more,
    unless offline; a second mismatch means the Hub itself serves other bytes than the card pins.
    """
    try:
        from huggingface_hub import constants
    except ImportError:
        raise DistillhubError('hf:// sources need huggingface_hub: pip install "distillhub[hub]"') from None
    local_only = offline() or constants.HF_HUB_OFFLINE
    label = f"hf://{repo}@{revision or 'main'}/{filename}"
    local = _hub_file(repo, filename, revision, local_only=local_only, max_bytes=max_bytes)
    try:
        copy_verified(local, dest, sha256, label=label)
    except ChecksumError:
        if local_only:
            raise
        local = _hub_file(repo, filename, revision, local_only=False, force=True, max_bytes=max_bytes)
        copy_verified(local, dest, sha256, label=label)
    return local.parent.name if local.parent.parent.name == "snapshots" else None


def download_artifact(repo: str, revision: str | None, art: Path, sha: str | None) -> str | None:
    """dataset.safetensors and README.md of ``repo`` at ``revision`` into ``art`` (and the card's preview
    picture where the card embeds it); returns the commit they came from."""
    from distillhub.artifact import CARD_FILE, PREVIEW_FILE, TENSORS_FILE
    from distillhub.limits import MAX_PREVIEW_BYTES, MAX_TEXT_BYTES

    commit = hf_download(repo, TENSORS_FILE, art / TENSORS_FILE, sha, revision=revision)
    pinned = commit or revision  # the card and picture of the very commit the tensors came from
    hf_download(repo, CARD_FILE, art / CARD_FILE, None, revision=pinned, max_bytes=MAX_TEXT_BYTES)
    from distillhub.safeload import read_bytes

    try:  # a card too large or not a file is named when the artifact is verified; here it only has no picture
        embeds = f"]({PREVIEW_FILE})".encode() in read_bytes(art / CARD_FILE, kind="dataset card")
    except DistillhubError:
        embeds = False
    if embeds:
        try:
            hf_download(repo, PREVIEW_FILE, art / PREVIEW_FILE, None, revision=pinned, max_bytes=MAX_PREVIEW_BYTES)
        except (DatasetNotFoundError, SourceUnavailableError):  # a picture the repo lacks or that is out of reach:
            pass  # the data still pulls
        except InvalidDatasetError as e:  # a picture too large to be one: the data still pulls, without it
            warnings.warn(f"{e}; pulled without the picture", stacklevel=2)
            (art / PREVIEW_FILE).unlink(missing_ok=True)
    return commit


class HfSource(CardSource):
    """``source: {kind: hf, repo: org/name, revision: <40-hex commit>}``.

    ``name@<commit>`` may name another commit of the repo: it is fetched (its tensors must still
    match the card's sha256) and cached beside the pinned one, and is then known to ``show``.
    """

    kind = "hf"
    required = ("repo", "revision")
    strings = ("repo",)

    @classmethod
    def check_card(cls, src: dict[str, Any], where: str) -> None:
        super().check_card(src, where)
        if not _REV.match(str(src["revision"])):
            raise InvalidDatasetError(f"{where}: field `source.revision` must pin a 40-hex commit",
                                      field="source.revision")
        try:
            parse_dataset_ref(f"{HF_SCHEME}{src['repo']}", what="field `source.repo`", pinned=False)
        except InvalidNameError as exc:
            raise InvalidDatasetError(f"{where}: {exc} (it names ORG/REPO)", field="source.repo") from None

    def knows(self, revision: str) -> bool:
        return super().knows(revision) or self.cached(revision) is not None

    def resolve(self, revision: str | None, asked: str) -> Target:
        return self.target(revision)  # any commit of the repo can be fetched; the index's sha256 still pins it

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        commit = download_artifact(self.spec["repo"], target.revision, art, target.sha256)
        return replace(target, record={"commit": commit})


class HfRepoSource:
    """``hf://org/repo[@revision]``, a repo outside the index: its own card pins its tensors.

    Cached under ``hf/org--repo/<commit>``; an unpinned reference always asks the Hub for the
    current commit (offline, huggingface_hub's cache answers for it).
    """

    kind = "hf"
    in_cache = True

    def __init__(self, repo: str) -> None:
        self.repo = repo
        self.key = f"hf/{repo.replace('/', '--')}"

    def resolve(self, revision: str | None, asked: str) -> Target:
        return Target(f"hf://{self.repo}", revision, None, f"hf://{self.repo}@{revision or 'main'}")

    def cached(self, revision: str | None = None) -> Path | None:
        return cache_entry(self.key, revision) if revision is not None else None

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        from distillhub.artifact import CARD_FILE
        from distillhub.card import parse_card, read_card_text

        commit = download_artifact(self.repo, target.revision, art, None)
        where = f"hf://{self.repo}/{CARD_FILE}"
        card = parse_card(read_card_text(art / CARD_FILE, source=where), source=where)
        revision = commit or target.revision
        return replace(target, revision=revision or "main", sha256=card.meta.get("sha256"),
                       label=f"hf://{self.repo}@{revision}")

    def verify(self, target: Target, art: Path) -> None:
        from distillhub.dataset import Dataset

        if target.sha256:
            check_tensors(art, target.sha256, target.label)
        Dataset.load(art)
