"""Moving bytes: local copies, ``https://`` downloads (or a mirror's copy of them), the offline switch.

Every transfer verifies a sha256 while it writes; a mismatch or an interrupted transfer removes the
partial file and raises. ``distillhub.dataset`` (which imports torch) is imported inside the
function that needs it, so that importing the registry does not import torch.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from tqdm.auto import tqdm

from distillhub.constants import DOWNLOAD_TIMEOUT, MIRROR, OFFLINE, env, env_flag
from distillhub.errors import ChecksumError, DatasetNotFoundError, DistillhubError, SourceUnavailableError

__all__ = ["copy_verified", "download_timeout", "fetch_url", "mirror_dir", "mirror_path", "offline", "size_limit"]

CHUNK = 1 << 16
SIZE_MARGIN = 1 << 16  # bytes accepted beyond a card's recorded size before a download is cut off
DEFAULT_DOWNLOAD_TIMEOUT = 600.0  # seconds for one file, all told


def offline() -> bool:
    """Whether ``HF_HUB_OFFLINE`` or ``DISTILLHUB_OFFLINE`` is set now (huggingface_hub reads its own once, at import)."""
    return env_flag(*OFFLINE)


def mirror_dir(mirror: str | os.PathLike | None = None) -> Path | None:
    """The mirror folder given (``--mirror``) or named by ``DISTILLHUB_MIRROR``, or None."""
    value = mirror or env(MIRROR)
    if not value:
        return None
    path = Path(value).expanduser()
    if not path.is_dir():
        from distillhub.errors import path_kind

        kind = path_kind(path)
        what = "does not exist" if kind == "nothing" else f"is {kind}, not a folder"
        raise SourceUnavailableError(f"mirror folder {path} {what} (from --mirror or DISTILLHUB_MIRROR)")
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


def size_limit(size: int | None) -> int | None:
    """The most bytes accepted for a file whose card records ``size``: the size plus a small margin."""
    return None if size is None else int(size) + SIZE_MARGIN


def download_timeout() -> float:
    """Seconds one file's download may take in all: ``DISTILLHUB_DOWNLOAD_TIMEOUT``, default 600."""
    text = (env(DOWNLOAD_TIMEOUT) or "").strip()
    if not text:
        return DEFAULT_DOWNLOAD_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0 or value == float("inf"):
        raise DistillhubError(f"DISTILLHUB_DOWNLOAD_TIMEOUT must be a positive number of seconds, got {text!r}")
    return value


def copy_verified(src: Path, dest: Path, sha256: str | None, *, label: str | None = None,
                  size: int | None = None, progress: bool = False, desc: str | None = None) -> Path:
    """Copy ``src`` to ``dest`` verifying ``sha256``; refuse a source that is not a regular file (a FIFO
    would block, ``/dev/zero`` never ends) or that is larger than the recorded ``size`` allows. ``progress``
    draws a bar (``desc`` names it)."""
    from distillhub.artifact import file_problem

    label = label or str(src)
    problem = file_problem(src)
    if problem is not None:
        raise SourceUnavailableError(f"{label}: {src} {problem}")
    limit = size_limit(size)
    if limit is not None and src.stat().st_size > limit:
        raise SourceUnavailableError(f"{label}: {src} holds {src.stat().st_size} bytes but the card records {size}; "
                                     "nothing was cached")
    h = hashlib.sha256()
    with open(src, "rb") as fin, open(dest, "wb") as fout, tqdm(
            total=src.stat().st_size, unit="B", unit_scale=True, desc=desc or src.name, disable=not progress,
            leave=False) as bar:
        for block in iter(lambda: fin.read(CHUNK), b""):
            h.update(block)
            fout.write(block)
            bar.update(len(block))
    _verify(dest, h.hexdigest(), sha256, label)
    return dest


def fetch_url(url: str, dest: Path, sha256: str | None, *, size: int | None = None, mirror: Path | None = None,
              progress: bool = True, timeout: float = 30.0, deadline: float | None = None) -> Path:
    """Download ``url`` (or take it from ``mirror``) into ``dest``, verifying ``sha256``.

    ``size`` (the card's ``bytes``) caps what is accepted: a server announcing or sending more than
    :func:`size_limit` is cut off at once rather than after gigabytes. ``timeout`` is the longest
    silence tolerated, ``deadline`` (default :func:`download_timeout`) the whole transfer's budget, so a
    server trickling a byte every few seconds cannot hold a pull for hours.
    """
    if mirror is not None:
        local = mirror_path(url, mirror)
        if local is None:
            raise SourceUnavailableError(f"the mirror {mirror} holds no copy of {url}")
        copy_verified(local, dest, sha256, label=f"{local} (mirror of {url})", size=size, progress=progress,
                      desc=f"{local.name} (from the mirror)")
        if progress:  # what the bar said, kept once the bar is gone
            tqdm.write(f"{Path(urllib.parse.urlparse(url).path).name}: taken from the mirror, {local} (sha256 "
                       "verified)", file=sys.stderr)
        return dest
    if offline():
        raise SourceUnavailableError(f"offline (HF_HUB_OFFLINE/DISTILLHUB_OFFLINE is set) and {url} is not cached")
    scheme = urllib.parse.urlparse(url).scheme
    if scheme not in ("http", "https"):
        raise DistillhubError(f"unsupported URL scheme in {url}; use https://, hf:// or a local path")
    budget = download_timeout() if deadline is None else deadline
    end = time.monotonic() + budget
    limit = size_limit(size)
    host = urllib.parse.urlparse(url).netloc
    try:
        resp = urllib.request.urlopen(urllib.request.Request(url, headers={"User-Agent": "distillhub"}),
                                      timeout=min(timeout, budget))
    except urllib.error.HTTPError as exc:
        if exc.code == 404:
            raise DatasetNotFoundError(f"{url} not found on the server (HTTP 404)", name=url) from None
        raise SourceUnavailableError(f"{url}: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise SourceUnavailableError(f"cannot reach {host}: {reason}; check the network, or use --mirror DIR") from None
    with resp:
        total = int(resp.headers.get("Content-Length") or 0) or None
        if limit is not None and total is not None and total > limit:
            raise SourceUnavailableError(f"{url}: the server announces {total} bytes but the card records {size}; "
                                         "refusing to download it, nothing was cached")
        got, digest = _stream(resp, url, dest, total=total, limit=limit, size=size, end=end, budget=budget,
                              timeout=timeout, progress=progress)
    if total is not None and got != total:
        dest.unlink(missing_ok=True)
        raise SourceUnavailableError(f"download of {url} interrupted after {got} of {total} bytes; nothing was cached")
    _verify(dest, digest, sha256, url)
    return dest


def _stream(resp, url: str, dest: Path, *, total: int | None, limit: int | None, size: int | None, end: float,
            budget: float, timeout: float, progress: bool) -> tuple[int, str]:
    """Copy the body to ``dest``; returns the byte count and sha256. Any failure removes ``dest``."""
    sock = getattr(getattr(resp.fp, "raw", None), "_sock", None)  # to bound each wait by the time left
    h = hashlib.sha256()
    got = 0
    of = f" of {total}" if total is not None else ""
    try:
        with open(dest, "wb") as fout, tqdm(total=total, unit="B", unit_scale=True, desc=Path(url).name,
                                            disable=not progress, leave=False) as bar:
            while True:
                left = end - time.monotonic()
                if left <= 0:
                    raise SourceUnavailableError(
                        f"download of {url} did not finish within {budget:g} s ({got}{of} bytes arrived; "
                        "DISTILLHUB_DOWNLOAD_TIMEOUT sets the limit); nothing was cached")
                if sock is not None:
                    sock.settimeout(min(timeout, left))
                try:
                    block = resp.read1(CHUNK)  # whatever has arrived: the count stays true if the next read fails
                except TimeoutError:
                    if end - time.monotonic() <= 0:
                        continue  # the deadline, not the server's silence: say so above
                    raise SourceUnavailableError(f"download of {url} stalled: nothing for {timeout:g} s after {got}{of} "
                                                 "bytes; nothing was cached") from None
                except (OSError, ValueError) as exc:  # connection reset, IncompleteRead
                    raise SourceUnavailableError(f"download of {url} interrupted after {got}{of} bytes "
                                                 f"({exc.__class__.__name__}); nothing was cached") from None
                if not block:
                    break
                got += len(block)
                if limit is not None and got > limit:
                    raise SourceUnavailableError(f"download of {url} stopped after {got} bytes: the card records "
                                                 f"{size}, the server sends more; nothing was cached")
                h.update(block)
                fout.write(block)
                bar.update(len(block))
    except BaseException:
        dest.unlink(missing_ok=True)
        raise
    return got, h.hexdigest()
