"""Where bytes come from: bundled data, local folders, ``https://`` URLs (or a mirror of them),
and Hugging Face dataset repositories through huggingface_hub's own download functions.

Every fetch verifies a sha256 while it writes; a mismatch or an interrupted transfer removes
the partial file and raises.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from tqdm.auto import tqdm

from distillhub.errors import ChecksumError, DatasetNotFoundError, DistillhubError, SourceUnavailableError

__all__ = ["mirror_dir", "mirror_path", "fetch_url", "copy_verified", "hf_download", "offline", "parse_hf"]

CHUNK = 1 << 16


def offline() -> bool:
    return any(os.environ.get(v, "").lower() in ("1", "true", "yes", "on") for v in ("HF_HUB_OFFLINE", "DISTILLHUB_OFFLINE"))


def mirror_dir(mirror: str | os.PathLike | None = None) -> Path | None:
    value = mirror or os.environ.get("DISTILLHUB_MIRROR")
    if not value:
        return None
    path = Path(value).expanduser()
    if not path.is_dir():
        raise SourceUnavailableError(f"mirror folder {path} does not exist (from --mirror or DISTILLHUB_MIRROR)")
    return path


def mirror_path(url: str, mirror: Path) -> Path | None:
    """The mirror's copy of ``url``: ``mirror/<host>/<path>`` or ``mirror/<any trailing part of the path>``."""
    parsed = urllib.parse.urlparse(url)
    parts = [p for p in urllib.parse.unquote(parsed.path).split("/") if p]
    candidates = [mirror / parsed.netloc / Path(*parts)] if parts else []
    candidates += [mirror / Path(*parts[i:]) for i in range(len(parts))]
    return next((c for c in candidates if c.is_file()), None)


def _verify(path: Path, digest: str, expected: str | None, label: str) -> None:
    if expected and digest != expected:
        path.unlink(missing_ok=True)
        raise ChecksumError(label, expected, digest)


def copy_verified(src: Path, dest: Path, sha256: str | None, *, label: str | None = None) -> Path:
    h = hashlib.sha256()
    with open(src, "rb") as fin, open(dest, "wb") as fout:
        for block in iter(lambda: fin.read(CHUNK), b""):
            h.update(block)
            fout.write(block)
    _verify(dest, h.hexdigest(), sha256, label or str(src))
    return dest


def fetch_url(url: str, dest: Path, sha256: str | None, *, mirror: Path | None = None, progress: bool = True,
              timeout: float = 30.0) -> Path:
    """Download ``url`` (or take it from ``mirror``) into ``dest``, verifying ``sha256``."""
    if mirror is not None:
        local = mirror_path(url, mirror)
        if local is None:
            raise SourceUnavailableError(f"the mirror {mirror} holds no copy of {url}")
        return copy_verified(local, dest, sha256, label=f"{local} (mirror of {url})")
    if offline():
        raise SourceUnavailableError(f"offline (HF_HUB_OFFLINE/DISTILLHUB_OFFLINE is set) and {url} is not cached")
    scheme = urllib.parse.urlparse(url).scheme
    if scheme not in ("http", "https"):
        raise DistillhubError(f"unsupported URL scheme in {url}; use https://, hf:// or a local path")
    host = urllib.parse.urlparse(url).netloc
    try:
        resp = urllib.request.urlopen(urllib.request.Request(url, headers={"User-Agent": "distillhub"}), timeout=timeout)
    except urllib.error.HTTPError as exc:
        if exc.code == 404:
            raise DatasetNotFoundError(f"{url} not found on the server (HTTP 404)", name=url) from None
        raise SourceUnavailableError(f"{url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise SourceUnavailableError(f"cannot reach {host}: {reason}; check the network, or use --mirror DIR") from None
    total = int(resp.headers.get("Content-Length") or 0) or None
    h = hashlib.sha256()
    got = 0
    try:
        with resp, open(dest, "wb") as fout, tqdm(total=total, unit="B", unit_scale=True, desc=Path(url).name,
                                                  disable=not progress, leave=False) as bar:
            while True:
                try:
                    block = resp.read(CHUNK)
                except (OSError, ValueError) as exc:  # connection reset, IncompleteRead
                    raise SourceUnavailableError(f"download of {url} interrupted after {got} bytes ({exc.__class__.__name__})") from None
                if not block:
                    break
                h.update(block)
                fout.write(block)
                got += len(block)
                bar.update(len(block))
    except BaseException:
        dest.unlink(missing_ok=True)
        raise
    if total is not None and got != total:
        dest.unlink(missing_ok=True)
        raise SourceUnavailableError(f"download of {url} interrupted after {got} of {total} bytes; nothing was cached")
    _verify(dest, h.hexdigest(), sha256, url)
    return dest


def parse_hf(ref: str) -> tuple[str, str | None]:
    """``hf://org/repo[@rev]`` -> (``org/repo``, rev)."""
    body = ref[len("hf://"):]
    repo, _, rev = body.partition("@")
    if repo.count("/") != 1 or not all(repo.split("/")):
        raise DistillhubError(f"malformed Hugging Face reference `{ref}`: expected hf://org/repo or hf://org/repo@revision")
    return repo, rev or None


def _hf_error(exc: Exception, repo: str, revision: str | None, filename: str) -> Exception:
    from huggingface_hub import errors as hf_errors

    if isinstance(exc, hf_errors.RepositoryNotFoundError):
        return DatasetNotFoundError(f"Hugging Face dataset repo {repo} not found (or not accessible)", name=repo)
    if isinstance(exc, hf_errors.RevisionNotFoundError):
        return DatasetNotFoundError(f"revision {revision} not found in hf://{repo}", name=f"{repo}@{revision}")
    if isinstance(exc, hf_errors.EntryNotFoundError):
        return DatasetNotFoundError(f"hf://{repo}@{revision or 'main'} has no file {filename}", name=repo)
    if isinstance(exc, hf_errors.LocalEntryNotFoundError):
        return SourceUnavailableError(f"cannot reach the Hugging Face Hub for hf://{repo} and {filename} is not cached "
                                      "(offline, or the server is down)")
    if isinstance(exc, hf_errors.HfHubHTTPError):
        return SourceUnavailableError(f"the Hugging Face Hub refused hf://{repo}: {str(exc).splitlines()[0][:200]}")
    return SourceUnavailableError(f"cannot reach the Hugging Face Hub for hf://{repo}: {exc.__class__.__name__}")


def hf_endpoint() -> str | None:
    return os.environ.get("HF_ENDPOINT") or None


def hf_download(repo: str, filename: str, dest: Path, sha256: str | None, *, revision: str | None,
                progress: bool = True) -> tuple[Path, str | None]:
    """Fetch one file of a dataset repo with ``huggingface_hub.hf_hub_download``; returns (path, commit)."""
    try:
        from huggingface_hub import hf_hub_download
    except ImportError:
        raise DistillhubError('hf:// sources need huggingface_hub: pip install "distillhub[hub]"') from None
    if offline():
        raise SourceUnavailableError(f"offline (HF_HUB_OFFLINE is set) and hf://{repo}@{revision or 'main'} is not cached")
    cache = dest.parent / ".hf-cache"
    try:
        local = hf_hub_download(repo_id=repo, filename=filename, repo_type="dataset", revision=revision,
                                cache_dir=str(cache), endpoint=hf_endpoint())
    except Exception as exc:  # noqa: BLE001 - every client failure becomes one clear line
        raise _hf_error(exc, repo, revision, filename) from None
    commit = Path(local).parent.name if Path(local).parent.parent.name == "snapshots" else None
    copy_verified(Path(local), dest, sha256, label=f"hf://{repo}@{revision or 'main'}/{filename}")
    shutil.rmtree(cache, ignore_errors=True)
    return dest, commit
