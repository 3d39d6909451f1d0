"""Local HTTP servers for tests: a minimal Hugging Face Hub and a plain static file server.

Both are pure standard library (``http.server`` + ``threading``), bind only ``127.0.0.1`` on an
ephemeral port, run in a daemon thread and shut down cleanly. They are context managers::

    with HubServer() as hub:
        api = HfApi(endpoint=hub.endpoint, token="x")
        api.create_repo("org/name", repo_type="dataset", exist_ok=True)
        ...

``HubServer`` speaks enough of the Hub protocol for the real ``huggingface_hub`` client (checked
against 2.7.0) to create repos, push with ``upload_folder``/``create_commit``/``upload_file``, pull
with ``hf_hub_download``/``snapshot_download`` and query ``repo_info``/``list_repo_files``/
``list_repo_tree``/``list_repo_refs``/``list_repo_commits``. Every file is uploaded inline: the
"preupload" endpoint always answers ``uploadMode: "regular"``, so no LFS or Xet transfer is ever
needed, and downloads carry no ``X-Xet-*`` headers, so the client always falls back to a plain
HTTP GET (even when ``hf_xet`` is installed).

Endpoints (``{type}`` is ``model``/``dataset``/``space``, ``{prefix}`` is ``""``/``datasets/``/``spaces/``):

    POST   /api/repos/create                               create a repo (409 + {"url"} if it exists)
    DELETE /api/repos/delete                               delete a repo
    POST   /api/validate-yaml                              README.md metadata check (always valid)
    GET    /api/whoami-v2                                  a fixed user ("user")
    GET    /api/{type}s/{ns}/{name}[/revision/{rev}]       repo info (sha, siblings, ...)
    GET    /api/{type}s/{ns}/{name}/tree/{rev}[/{path}]    tree listing (?recursive=, ?expand=)
    GET    /api/{type}s/{ns}/{name}/refs                   branches
    GET    /api/{type}s/{ns}/{name}/commits/{rev}          history, newest first
    POST   /api/{type}s/{ns}/{name}/preupload/{rev}        upload modes: always "regular"
    POST   /api/{type}s/{ns}/{name}/commit/{rev}           NDJSON commit (base64 "file", "deletedFile",
                                                           "deletedFolder", "lfsFile" for known blobs)
    HEAD   /{prefix}{ns}/{name}/resolve/{rev}/{path}       file metadata (X-Repo-Commit, ETag, Content-Length)
    GET    /{prefix}{ns}/{name}/resolve/{rev}/{path}       file content (single ``Range: bytes=`` supported)

Errors carry ``X-Error-Code`` (``RepoNotFound`` / ``RevisionNotFound`` / ``EntryNotFound``) and
``X-Error-Message`` headers plus a JSON ``{"error": ...}`` body, which is what the client's
``hf_raise_for_status`` maps to ``RepositoryNotFoundError`` / ``RevisionNotFoundError`` /
``RemoteEntryNotFoundError``.
"""

from __future__ import annotations

import base64
import hashlib
import http.server
import json
import os
import re
import socket
import tempfile
import threading
from datetime import datetime, timezone
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, quote, unquote, urlsplit

__all__ = ["FileServer", "HubServer", "git_blob_oid"]

_REPO_TYPES = ("model", "dataset", "space")
_URL_PREFIX = {"model": "", "dataset": "datasets/", "space": "spaces/"}
_SHA_RE = re.compile(r"^[0-9a-f]{40}$")
_SEGMENT_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_MAX_BODY = 256 * 1024 * 1024  # refuse request bodies above this (413)
_SOCKET_TIMEOUT = 10.0  # seconds a connection may stay silent before it is dropped
_CHUNK = 64 * 1024
_ENDLESS_CAP = 64 * 1024 * 1024  # an "endless" body stops here, so a client that never hangs up still ends
_STALL_MAX_S = 60.0  # a stalled response gives up after this long even if the server is not stopped


def git_blob_oid(data: bytes) -> str:
    """The git blob sha1 of ``data`` (what the Hub uses as ETag / ``oid`` for regular files)."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def _now_iso() -> str:
    """Current UTC time in the Hub's format ('%Y-%m-%dT%H:%M:%S.%fZ', milliseconds)."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def _validate_repo_path(path: str) -> str:
    """A relative POSIX path inside a repo, or ValueError."""
    if not path or path.startswith("/") or "\\" in path or "\0" in path:
        raise ValueError(f"invalid path in repo: {path!r}")
    parts = path.split("/")
    if any(p in ("", ".", "..") for p in parts) or parts[0] == ".git":
        raise ValueError(f"invalid path in repo: {path!r}")
    return path


class _HttpError(Exception):
    """Raised inside handlers; turned into an error response."""

    def __init__(
        self, status: int, message: str, code: str | None = None, headers: dict[str, str] | None = None, **body: Any
    ):
        super().__init__(message)
        self.status = status
        self.message = message
        self.code = code
        self.headers = headers or {}
        self.body = body


# --------------------------------------------------------------------------------------------- base


class _Server(http.server.ThreadingHTTPServer):
    """Threading server that tracks its connections so ``stop()`` can cut them and join handlers."""

    daemon_threads = True
    allow_reuse_address = True
    block_on_close = False

    def __init__(self, handler_cls: type, owner: _BaseServer):
        self.owner = owner
        self._conn_lock = threading.Lock()
        self._conns: set[socket.socket] = set()
        self._handler_threads: set[threading.Thread] = set()
        super().__init__(("127.0.0.1", 0), handler_cls)

    def process_request(self, request, client_address):  # one thread per connection
        t = threading.Thread(target=self.process_request_thread, args=(request, client_address), daemon=True)
        with self._conn_lock:
            self._conns.add(request)
            self._handler_threads.add(t)
        t.start()

    def process_request_thread(self, request, client_address):
        try:
            super().process_request_thread(request, client_address)
        finally:
            with self._conn_lock:
                self._conns.discard(request)
                self._handler_threads.discard(threading.current_thread())

    def cut_connections(self, join_timeout: float = 2.0) -> None:
        with self._conn_lock:
            conns, threads = list(self._conns), list(self._handler_threads)
        for conn in conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        for t in threads:
            t.join(join_timeout)


class _BaseHandler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # but one request per connection: every response says "Connection: close"
    timeout = _SOCKET_TIMEOUT
    server: _Server

    def log_message(self, format, *args):  # keep test output quiet
        pass

    def _record(self) -> None:
        owner = self.server.owner
        with owner._lock:
            owner.requests.append((self.command, urlsplit(self.path).path))
            owner.request_headers.append(dict(self.headers.items()))

    def _send_head(self, status: int, headers: dict[str, str]) -> None:
        self.close_connection = True
        self.send_response(status)
        for k, v in headers.items():
            self.send_header(k, v)
        self.send_header("Connection", "close")
        self.end_headers()

    def _send_bytes(self, status: int, body: bytes, headers: dict[str, str] | None = None) -> None:
        hdrs = {"Content-Length": str(len(body)), **(headers or {})}
        self._send_head(status, hdrs)
        if self.command != "HEAD" and body:
            self.wfile.write(body)

    def _send_json(self, status: int, obj: Any, headers: dict[str, str] | None = None) -> None:
        self._send_bytes(status, json.dumps(obj).encode(), {"Content-Type": "application/json", **(headers or {})})

    def _send_error(self, err: _HttpError) -> None:
        headers = dict(err.headers)
        if err.code is not None:
            headers["X-Error-Code"] = err.code
        # header values must be latin-1 and single-line
        headers["X-Error-Message"] = err.message.encode("ascii", "replace").decode().replace("\n", " ")
        self._send_json(err.status, {"error": err.message, **err.body}, headers)

    def _read_body(self) -> bytes:
        if "chunked" in self.headers.get("Transfer-Encoding", "").lower():
            out = bytearray()
            while True:
                size_line = self.rfile.readline(1024)
                if not size_line:
                    raise _HttpError(400, "truncated chunked body")
                size = int(size_line.split(b";")[0].strip() or b"0", 16)
                if size == 0:
                    while self.rfile.readline(1024) not in (b"\r\n", b"\n", b""):
                        pass  # trailers
                    return bytes(out)
                if len(out) + size > _MAX_BODY:
                    raise _HttpError(413, "request body too large")
                out += self.rfile.read(size)
                self.rfile.readline(1024)
        length = int(self.headers.get("Content-Length") or 0)
        if length > _MAX_BODY:
            raise _HttpError(413, "request body too large")
        data = self.rfile.read(length) if length else b""
        if len(data) != length:
            raise _HttpError(400, "truncated request body")
        return data

    @staticmethod
    def _parse_range(header: str | None, total: int) -> tuple[int, int] | None:
        """(start, end_inclusive) for a single 'bytes=' range, None for no/ignored range; 416 if unsatisfiable."""
        if not header:
            return None
        m = re.fullmatch(r"\s*bytes\s*=\s*(\d*)\s*-\s*(\d*)\s*", header)
        if m is None or (m.group(1) == "" and m.group(2) == ""):
            return None  # multi-range or malformed: ignore, serve the whole file
        if m.group(1) == "":  # suffix range: last N bytes
            n = int(m.group(2))
            if n == 0:
                raise _HttpError(416, "range not satisfiable", headers={"Content-Range": f"bytes */{total}"})
            return max(total - n, 0), total - 1
        start = int(m.group(1))
        end = int(m.group(2)) if m.group(2) else total - 1
        if start >= total or end < start:
            raise _HttpError(416, "range not satisfiable", headers={"Content-Range": f"bytes */{total}"})
        return start, min(end, total - 1)


class _BaseServer:
    """Shared lifecycle: start in __init__, ``endpoint``, ``requests``, ``stop()``, context manager."""

    _handler_cls: type

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self.requests: list[tuple[str, str]] = []  # (method, URL path without query), in arrival order
        self.request_headers: list[dict[str, str]] = []  # the headers of each request, same order
        self._httpd = _Server(self._handler_cls, self)
        self.host, self.port = self._httpd.server_address[:2]
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self._stopped = False
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, kwargs={"poll_interval": 0.05}, name=type(self).__name__, daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Stop serving, close the listening socket, cut open connections, join threads. Idempotent."""
        with self._lock:
            if self._stopped:
                return
            self._stopped = True
        self._httpd.shutdown()
        self._httpd.server_close()
        self._httpd.cut_connections()
        self._thread.join(5)

    def clear_requests(self) -> None:
        with self._lock:
            self.requests.clear()
            self.request_headers.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# --------------------------------------------------------------------------------------------- file server


class _FileHandler(_BaseHandler):
    def do_HEAD(self) -> None:
        self._serve()

    def do_GET(self) -> None:
        self._serve()

    def _serve(self) -> None:
        self._record()
        owner: FileServer = self.server.owner  # type: ignore[assignment]
        try:
            path = owner._resolve(unquote(urlsplit(self.path).path))
            if path is None:
                raise _HttpError(404, "not found")
            total = path.stat().st_size
            rng = self._parse_range(self.headers.get("Range"), total)
        except _HttpError as err:
            return self._send_error(err)
        start, end = rng if rng is not None else (0, total - 1)
        length = end - start + 1 if total else 0
        headers = {
            "Content-Length": str(length),
            "Content-Type": "application/octet-stream",
            "Accept-Ranges": "bytes",
        }
        if rng is not None:
            headers["Content-Range"] = f"bytes {start}-{end}/{total}"
        if owner.announce_length is not None:
            headers["Content-Length"] = str(owner.announce_length)
        elif owner.endless:
            del headers["Content-Length"]  # a body that ends when the connection does
        if self.command == "GET" and owner.gather:
            owner._gather_wait()
        self._send_head(206 if rng is not None else 200, headers)
        if self.command == "HEAD":
            return
        budget = owner.truncate_after if owner.truncate_after is not None else length
        budget = min(max(budget, 0), length)
        if owner.endless:
            budget = length + _ENDLESS_CAP
        stall = owner.stall_after
        sent = 0
        try:
            for chunk in self._body(path, start, budget, owner):
                if stall is not None and sent + len(chunk) >= stall:
                    self.wfile.write(chunk[: stall - sent])
                    self.wfile.flush()
                    owner._released.wait(_STALL_MAX_S)  # hold the connection open, silent, until the server stops
                    return
                if owner.trickle_s:
                    for i in range(len(chunk)):
                        self.wfile.write(chunk[i : i + 1])
                        self.wfile.flush()
                        if owner._released.wait(owner.trickle_s):
                            return
                else:
                    self.wfile.write(chunk)
                sent += len(chunk)
            self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            pass
        # close_connection is set: the connection is closed now, short of Content-Length if truncated.

    @staticmethod
    def _body(path: Path, start: int, budget: int, owner: FileServer):
        """The file's bytes from ``start`` (then zeros, for an endless body), ``budget`` bytes at most."""
        with open(path, "rb") as f:
            f.seek(start)
            while budget > 0:
                chunk = f.read(min(_CHUNK, budget))
                if not chunk:
                    break
                budget -= len(chunk)
                yield chunk
        while owner.endless and budget > 0 and not owner._released.is_set():
            chunk = bytes(min(_CHUNK, budget))
            budget -= len(chunk)
            yield chunk


class FileServer(_BaseServer):
    """Static file server for ``directory`` (GET and HEAD, Content-Length, 404 for missing files).

    ``truncate_after``: if not None, every GET body stops after that many bytes and the connection is
    closed, although ``Content-Length`` announced the full length (an interrupted download). It is read
    per request, so a test may set ``server.truncate_after = None`` to "repair the network".
    A single ``Range: bytes=start-[end]`` is honoured (206 + Content-Range), so resuming clients work;
    truncation then applies to each ranged response.

    Misbehaving servers, each also an attribute read per request:

    - ``announce_length``: the ``Content-Length`` to announce instead of the file's (a server that lies);
    - ``endless``: after the file, zeros until the client hangs up (at most 64 MiB); no ``Content-Length``
      unless ``announce_length`` gives one;
    - ``trickle_s``: the body one byte at a time, this many seconds apart;
    - ``stall_after``: send that many bytes, then hold the connection open and silent until ``stop()``;
    - ``gather``: hold the first GETs until that many are waiting (at most ``gather_s``), then answer them
      all at once, so concurrent clients race each other.
    """

    _handler_cls = _FileHandler

    def __init__(self, directory: str | os.PathLike, *, truncate_after: int | None = None,
                 announce_length: int | None = None, endless: bool = False, trickle_s: float | None = None,
                 stall_after: int | None = None, gather: int | None = None, gather_s: float = 3.0) -> None:
        self.directory = Path(directory).resolve()
        if not self.directory.is_dir():
            raise NotADirectoryError(self.directory)
        self.truncate_after = truncate_after
        self.announce_length = announce_length
        self.endless = endless
        self.trickle_s = trickle_s
        self.stall_after = stall_after
        self.gather = gather
        self.gather_s = gather_s
        self._gather_done = False
        self._released = threading.Event()  # set by stop(): stalled and trickling responses end
        self._gathered = threading.Condition()
        self._waiting = 0
        super().__init__()

    def stop(self) -> None:
        self._released.set()
        super().stop()

    def _gather_wait(self) -> None:
        """Hold the first ``gather`` GETs until all of them wait, then release them together; a GET that
        waits ``gather_s`` in vain releases the rest, and later GETs are answered at once."""
        with self._gathered:
            self._waiting += 1
            if self._waiting >= (self.gather or 0) or self._gather_done:
                self._gather_done = True
                self._gathered.notify_all()
                return
            self._gathered.wait_for(lambda: self._gather_done or self._waiting >= (self.gather or 0),
                                    timeout=self.gather_s)
            self._gather_done = True
            self._gathered.notify_all()

    def url(self, relpath: str) -> str:
        """The URL of ``relpath`` (relative to the served directory)."""
        return f"{self.endpoint}/{quote(relpath.lstrip('/'))}"

    def _resolve(self, url_path: str) -> Path | None:
        rel = url_path.lstrip("/")
        if not rel:
            return None
        candidate = (self.directory / rel).resolve()
        try:
            candidate.relative_to(self.directory)
        except ValueError:
            return None  # path traversal
        return candidate if candidate.is_file() else None


# --------------------------------------------------------------------------------------------- hub storage


class _Commit:
    __slots__ = ("date", "description", "files", "parent", "sha", "summary")

    def __init__(self, sha: str, parent: str | None, summary: str, description: str, files: dict[str, str], date: str):
        self.sha, self.parent, self.summary, self.description = sha, parent, summary, description
        self.files = files  # path -> blob oid (git sha1)
        self.date = date

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class _Repo:
    def __init__(self, repo_type: str, repo_id: str, private: bool = False, created_at: str | None = None):
        self.repo_type = repo_type
        self.repo_id = repo_id
        self.private = private
        self.created_at = created_at or _now_iso()
        self.commits: dict[str, _Commit] = {}
        self.refs: dict[str, str] = {}  # branch name -> commit sha

    def resolve(self, revision: str | None) -> str | None:
        rev = revision or "main"
        rev = rev.removeprefix("refs/heads/")
        if rev in self.refs:
            return self.refs[rev]
        if _SHA_RE.fullmatch(rev) and rev in self.commits:
            return rev
        return None

    def to_json(self) -> dict:
        return {
            "repo_type": self.repo_type,
            "repo_id": self.repo_id,
            "private": self.private,
            "created_at": self.created_at,
            "refs": self.refs,
            "commits": [c.to_json() for c in self.commits.values()],
        }

    @classmethod
    def from_json(cls, d: dict) -> _Repo:
        repo = cls(d["repo_type"], d["repo_id"], d["private"], d["created_at"])
        repo.refs = dict(d["refs"])
        for c in d["commits"]:
            repo.commits[c["sha"]] = _Commit(**c)
        return repo


class _HubStore:
    """Repos, commits and blobs. All public methods take the lock. Blobs are content-addressed (git sha1)."""

    def __init__(self, root: Path | None):
        self.lock = threading.RLock()
        self.root = Path(root) if root is not None else None
        self.repos: dict[tuple[str, str], _Repo] = {}
        self._blobs: dict[str, bytes] = {}  # in-memory blobs (root is None)
        self._sha256: dict[str, str] = {}  # sha256 hex -> git oid, for "lfsFile" references to known content
        if self.root is not None:
            (self.root / "blobs").mkdir(parents=True, exist_ok=True)
            state = self.root / "state.json"
            if state.is_file():
                data = json.loads(state.read_text())
                for d in data["repos"]:
                    repo = _Repo.from_json(d)
                    self.repos[(repo.repo_type, repo.repo_id)] = repo
                self._sha256 = dict(data.get("sha256", {}))

    # -- persistence
    def _save(self) -> None:
        if self.root is None:
            return
        data = {"repos": [r.to_json() for r in self.repos.values()], "sha256": self._sha256}
        fd, tmp = tempfile.mkstemp(dir=self.root, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        os.replace(tmp, self.root / "state.json")

    # -- blobs
    def put_blob(self, data: bytes) -> str:
        oid = git_blob_oid(data)
        with self.lock:
            self._sha256[hashlib.sha256(data).hexdigest()] = oid
            if self.root is None:
                self._blobs[oid] = bytes(data)
            else:
                path = self.root / "blobs" / oid
                if not path.exists():
                    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
                    with os.fdopen(fd, "wb") as f:
                        f.write(data)
                    os.replace(tmp, path)
        return oid

    def get_blob(self, oid: str) -> bytes:
        with self.lock:
            if self.root is None:
                return self._blobs[oid]
        return (self.root / "blobs" / oid).read_bytes()

    def blob_size(self, oid: str) -> int:
        with self.lock:
            if self.root is None:
                return len(self._blobs[oid])
        return (self.root / "blobs" / oid).stat().st_size

    def oid_for_sha256(self, sha256: str) -> str | None:
        with self.lock:
            return self._sha256.get(sha256.lower())

    # -- repos
    def get(self, repo_type: str, repo_id: str) -> _Repo:
        with self.lock:
            repo = self.repos.get((repo_type, repo_id))
        if repo is None:
            raise _HttpError(404, f"Repository not found: {repo_type} {repo_id}", "RepoNotFound")
        return repo

    def create_repo(self, repo_type: str, repo_id: str, private: bool = False) -> tuple[_Repo, bool]:
        """(repo, created). A new repo gets an empty initial commit on 'main' (the Hub adds .gitattributes)."""
        with self.lock:
            repo = self.repos.get((repo_type, repo_id))
            if repo is not None:
                return repo, False
            repo = _Repo(repo_type, repo_id, private)
            self.repos[(repo_type, repo_id)] = repo
            self._commit_locked(repo, "main", {}, "initial commit", "", create_branch=True)
            self._save()
            return repo, True

    def delete_repo(self, repo_type: str, repo_id: str) -> None:
        with self.lock:
            self.get(repo_type, repo_id)
            del self.repos[(repo_type, repo_id)]
            self._save()

    def resolve(self, repo: _Repo, revision: str | None) -> str:
        with self.lock:
            sha = repo.resolve(revision)
        if sha is None:
            raise _HttpError(404, f"Invalid rev id: {revision}", "RevisionNotFound")
        return sha

    def commit(
        self,
        repo: _Repo,
        branch: str,
        operations: list[tuple[str, str, str | None]],
        summary: str,
        description: str = "",
        parent_commit: str | None = None,
    ) -> str:
        """Apply ``operations`` ((kind, path, oid): kind in 'add', 'delete_file', 'delete_folder') on ``branch``."""
        with self.lock:
            branch = branch.removeprefix("refs/heads/")
            if branch not in repo.refs:
                if repo.resolve(branch) is not None:
                    raise _HttpError(400, f"Cannot commit to a commit id, only to a branch: {branch}")
                raise _HttpError(404, f"Invalid rev id: {branch}", "RevisionNotFound")
            head = repo.refs[branch]
            if parent_commit is not None and parent_commit != head:
                raise _HttpError(412, f"A commit has happened since. Parent {parent_commit} is not head {head}.")
            files = dict(repo.commits[head].files)
            for kind, path, oid in operations:
                if kind == "add":
                    files[path] = oid  # type: ignore[assignment]
                elif kind == "delete_file":
                    if path not in files:
                        raise _HttpError(404, f"A file with this name doesn't exist: {path}", "EntryNotFound")
                    del files[path]
                elif kind == "delete_folder":
                    prefix = path.rstrip("/") + "/"
                    doomed = [p for p in files if p.startswith(prefix)]
                    if not doomed:
                        raise _HttpError(404, f"A folder with this name doesn't exist: {path}", "EntryNotFound")
                    for p in doomed:
                        del files[p]
            sha = self._commit_locked(repo, branch, files, summary, description)
            self._save()
            return sha

    def _commit_locked(
        self, repo: _Repo, branch: str, files: dict[str, str], summary: str, description: str, create_branch=False
    ) -> str:
        parent = repo.refs.get(branch)
        if parent is None and not create_branch:
            raise _HttpError(404, f"Invalid rev id: {branch}", "RevisionNotFound")
        tree = hashlib.sha1("".join(f"{p}\0{o}\n" for p, o in sorted(files.items())).encode()).hexdigest()
        # Content-addressed like git (tree + parent + message), plus the repo, so shas never collide across repos.
        # The parent makes every commit on a branch unique, even when the tree does not change.
        text = f"repo {repo.repo_type}/{repo.repo_id}\ntree {tree}\nparent {parent or ''}\n\n{summary}\n\n{description}"
        sha = hashlib.sha1(text.encode()).hexdigest()
        repo.commits[sha] = _Commit(sha, parent, summary, description, dict(files), _now_iso())
        repo.refs[branch] = sha
        return sha

    def snapshot(self, repo: _Repo, sha: str) -> _Commit:
        with self.lock:
            return repo.commits[sha]


# --------------------------------------------------------------------------------------------- hub handler


class _HubHandler(_BaseHandler):
    def do_HEAD(self) -> None:
        self._dispatch()

    def do_GET(self) -> None:
        self._dispatch()

    def do_POST(self) -> None:
        self._dispatch()

    def do_PUT(self) -> None:
        self._dispatch()

    def do_DELETE(self) -> None:
        self._dispatch()

    @property
    def hub(self) -> HubServer:
        return self.server.owner  # type: ignore[return-value]

    @property
    def store(self) -> _HubStore:
        return self.hub._store

    def _dispatch(self) -> None:
        self._record()
        try:
            # read the body first so the client never sees a reset while still sending
            body = self._read_body() if self.command in ("POST", "PUT", "DELETE") else b""
            if self.hub.fail_status is not None:
                raise _HttpError(self.hub.fail_status, "test hub server: failing on purpose")
            split = urlsplit(self.path)
            query = parse_qs(split.query)
            segments = split.path.split("/")[1:]  # still percent-encoded
            if segments and segments[0] == "api":
                self._api(segments[1:], query, body)
            else:
                self._resolve_route(segments)
        except _HttpError as err:
            self._send_error(err)
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as exc:  # noqa: BLE001 - a bug in the server: answer 500 rather than hang the client
            self._send_error(_HttpError(500, f"test hub server error: {type(exc).__name__}: {exc}"))

    # -- helpers
    def _repo_url(self, repo: _Repo) -> str:
        return f"{self.hub.endpoint}/{_URL_PREFIX[repo.repo_type]}{repo.repo_id}"

    @staticmethod
    def _json_body(body: bytes) -> Any:
        try:
            return json.loads(body or b"{}")
        except ValueError as exc:
            raise _HttpError(400, f"invalid JSON body: {exc}") from None

    def _require(self, methods: tuple[str, ...]) -> None:
        if self.command not in methods:
            raise _HttpError(405, f"method {self.command} not allowed here")

    # -- /api/...
    def _api(self, seg: list[str], query: dict[str, list[str]], body: bytes) -> None:
        if seg == ["repos", "create"]:
            self._require(("POST",))
            return self._create_repo(self._json_body(body))
        if seg == ["repos", "delete"]:
            self._require(("DELETE",))
            d = self._json_body(body)
            repo_type = d.get("type") or "model"
            name = d.get("name", "")
            repo_id = f"{d['organization']}/{name}" if d.get("organization") else f"user/{name}"
            self.store.delete_repo(repo_type, repo_id)
            return self._send_json(200, {})
        if seg == ["validate-yaml"]:
            self._require(("POST",))
            return self._send_json(200, {"errors": [], "warnings": []})
        if seg and seg[0].startswith("whoami"):
            return self._send_json(
                200,
                {
                    "type": "user",
                    "id": "0" * 24,
                    "name": "user",
                    "fullname": "Test User",
                    "orgs": [],
                    "auth": {"type": "access_token", "accessToken": {"displayName": "test", "role": "write"}},
                },
            )
        if len(seg) >= 3 and seg[0] in ("models", "datasets", "spaces"):
            repo_type = seg[0][:-1]
            repo_id = f"{unquote(seg[1])}/{unquote(seg[2])}"
            return self._repo_api(repo_type, repo_id, seg[3:], query, body)
        raise _HttpError(404, f"Not found: {self.path}")

    def _create_repo(self, d: dict) -> None:
        repo_type = d.get("type") or "model"
        if repo_type not in _REPO_TYPES:
            raise _HttpError(400, f"invalid repo type: {repo_type}")
        name, org = d.get("name") or "", d.get("organization") or "user"
        if not (_SEGMENT_RE.fullmatch(name) and _SEGMENT_RE.fullmatch(org)):
            raise _HttpError(400, f"invalid repo id: {org}/{name}")
        private = bool(d.get("private")) or d.get("visibility") == "private"
        repo, created = self.store.create_repo(repo_type, f"{org}/{name}", private)
        url = self._repo_url(repo)
        if not created:
            raise _HttpError(409, f"You already created this {repo_type} repo", url=url)
        self._send_json(200, {"url": url, "name": repo.repo_id, "id": repo.repo_id})

    def _repo_api(self, repo_type: str, repo_id: str, rest: list[str], query: dict, body: bytes) -> None:
        repo = self.store.get(repo_type, repo_id)
        action = rest[0] if rest else ""
        if action == "" or action == "revision":
            self._require(("GET",))
            revision = unquote(rest[1]) if action == "revision" and len(rest) > 1 else "main"
            return self._repo_info(repo, revision, blobs=query.get("blobs", [""])[0].lower() in ("1", "true"))
        if action == "tree" and len(rest) >= 2:
            self._require(("GET",))
            path = unquote("/".join(rest[2:])).strip("/")
            flags = {k: query.get(k, ["false"])[0].lower() in ("1", "true") for k in ("recursive", "expand")}
            return self._tree(repo, unquote(rest[1]), path, **flags)
        if action == "refs":
            self._require(("GET",))
            with self.store.lock:
                branches = [{"name": b, "ref": f"refs/heads/{b}", "targetCommit": s} for b, s in repo.refs.items()]
            return self._send_json(200, {"branches": branches, "converts": [], "tags": [], "pullRequests": []})
        if action == "commits" and len(rest) >= 2:
            self._require(("GET",))
            return self._commits(repo, unquote(rest[1]))
        if action == "preupload" and len(rest) >= 2:
            self._require(("POST",))
            return self._preupload(repo, unquote(rest[1]), self._json_body(body))
        if action == "commit" and len(rest) >= 2:
            self._require(("POST",))
            if query.get("create_pr", ["0"])[0] not in ("0", "", "false"):
                raise _HttpError(400, "create_pr is not supported by the test hub server")
            return self._commit(repo, unquote(rest[1]), body)
        raise _HttpError(404, f"Not found: {self.path}")

    def _repo_info(self, repo: _Repo, revision: str, blobs: bool) -> None:
        sha = self.store.resolve(repo, revision)
        commit = self.store.snapshot(repo, sha)
        siblings = []
        for path, oid in sorted(commit.files.items()):
            entry: dict[str, Any] = {"rfilename": path}
            if blobs:
                entry.update(size=self.store.blob_size(oid), blobId=oid)
            siblings.append(entry)
        info = {
            "_id": hashlib.sha1(f"{repo.repo_type}/{repo.repo_id}".encode()).hexdigest()[:24],
            "id": repo.repo_id,
            "author": repo.repo_id.split("/")[0],
            "sha": sha,
            "createdAt": repo.created_at,
            "lastModified": commit.date,
            "private": repo.private,
            "gated": False,
            "disabled": False,
            "downloads": 0,
            "likes": 0,
            "tags": [],
            "siblings": siblings,
        }
        if repo.repo_type == "model":
            info["modelId"] = repo.repo_id
        self._send_json(200, info)

    def _tree(self, repo: _Repo, revision: str, path: str, recursive: bool, expand: bool) -> None:
        sha = self.store.resolve(repo, revision)
        commit = self.store.snapshot(repo, sha)
        prefix = f"{path}/" if path else ""
        if path and not any(p.startswith(prefix) for p in commit.files):
            raise _HttpError(404, f"Entry not found: {path}", "EntryNotFound", headers={"X-Repo-Commit": sha})
        last_commit = {"id": sha, "title": commit.summary, "date": commit.date}
        files: list[dict] = []
        dirs: dict[str, list[str]] = {}
        for p, oid in sorted(commit.files.items()):
            if not p.startswith(prefix):
                continue
            rel_parts = p[len(prefix) :].split("/")
            # every directory between `path` and the file
            for depth in range(1, len(rel_parts)):
                d = prefix + "/".join(rel_parts[:depth])
                dirs.setdefault(d, []).append(oid)
            if recursive or len(rel_parts) == 1:
                entry = {"type": "file", "oid": oid, "size": self.store.blob_size(oid), "path": p}
                if expand:
                    entry["lastCommit"] = last_commit
                files.append(entry)
        folders = []
        for d, oids in sorted(dirs.items()):
            if recursive or "/" not in d[len(prefix) :]:
                tree_oid = hashlib.sha1("".join(oids).encode()).hexdigest()
                entry = {"type": "directory", "oid": tree_oid, "size": 0, "path": d}
                if expand:
                    entry["lastCommit"] = last_commit
                folders.append(entry)
        self._send_json(200, folders + files)

    def _commits(self, repo: _Repo, revision: str) -> None:
        sha: str | None = self.store.resolve(repo, revision)
        out = []
        with self.store.lock:
            while sha is not None:
                c = repo.commits[sha]
                out.append(
                    {
                        "id": c.sha,
                        "authors": [{"user": "user"}],
                        "date": c.date,
                        "title": c.summary,
                        "message": c.description,
                    }
                )
                sha = c.parent
        self._send_json(200, out)

    def _preupload(self, repo: _Repo, revision: str, d: dict) -> None:
        sha = self.store.resolve(repo, revision)
        commit = self.store.snapshot(repo, sha)
        files = d.get("files")
        if not isinstance(files, list):
            raise _HttpError(400, "preupload: 'files' must be a list")
        out = []
        for f in files:
            path = f.get("path")
            # Always "regular": content goes inline (base64) in the commit, no LFS / Xet transfer.
            # "oid" of the current file lets the client skip unchanged files (as the Hub does).
            out.append({"path": path, "uploadMode": "regular", "shouldIgnore": False, "oid": commit.files.get(path)})
        self._send_json(200, {"files": out, "commitOid": sha})

    def _commit(self, repo: _Repo, revision: str, body: bytes) -> None:
        header: dict | None = None
        ops: list[tuple[str, str, str | None]] = []
        for line in body.splitlines():
            if not line.strip():
                continue
            try:
                item = json.loads(line)
                key, value = item["key"], item["value"]
            except (ValueError, KeyError, TypeError):
                raise _HttpError(400, "commit: malformed NDJSON line") from None
            try:
                if key == "header":
                    header = value
                elif key == "file":
                    path = _validate_repo_path(value["path"])
                    if value.get("encoding", "base64") != "base64":
                        raise _HttpError(400, f"commit: unsupported encoding {value.get('encoding')!r}")
                    data = base64.b64decode(value["content"], validate=True)
                    ops.append(("add", path, self.store.put_blob(data)))
                elif key == "lfsFile":
                    path = _validate_repo_path(value["path"])
                    oid = self.store.oid_for_sha256(value.get("oid", ""))
                    if oid is None:  # we never ask for LFS uploads, so the content must already be known
                        raise _HttpError(
                            400, f"commit: unknown LFS object for {path} (the test hub only takes inline files)"
                        )
                    ops.append(("add", path, oid))
                elif key == "deletedFile":
                    ops.append(("delete_file", _validate_repo_path(value["path"]), None))
                elif key == "deletedFolder":
                    ops.append(("delete_folder", _validate_repo_path(value["path"].rstrip("/")), None))
                else:
                    raise _HttpError(400, f"commit: unsupported operation {key!r}")
            except (ValueError, KeyError, TypeError) as exc:
                raise _HttpError(400, f"commit: bad {key} operation: {exc}") from None
        if header is None or not header.get("summary"):
            raise _HttpError(400, "commit: missing header / summary")
        sha = self.store.commit(
            repo, revision, ops, header["summary"], header.get("description") or "", header.get("parentCommit")
        )
        url = f"{self._repo_url(repo)}/commit/{sha}"
        self._send_json(200, {"success": True, "commitOid": sha, "commitUrl": url, "hookOutput": ""})

    # -- /{prefix}{ns}/{name}/resolve/{rev}/{path}
    def _resolve_route(self, seg: list[str]) -> None:
        repo_type = "model"
        if seg and seg[0] in ("datasets", "spaces"):
            repo_type, seg = seg[0][:-1], seg[1:]
        if len(seg) < 5 or seg[2] != "resolve":
            raise _HttpError(404, f"Not found: {self.path}")
        self._require(("GET", "HEAD"))
        repo = self.store.get(repo_type, f"{unquote(seg[0])}/{unquote(seg[1])}")
        sha = self.store.resolve(repo, unquote(seg[3]))
        commit = self.store.snapshot(repo, sha)
        filename = unquote("/".join(seg[4:]))
        oid = commit.files.get(filename)
        if oid is None:
            raise _HttpError(404, f"Entry not found: {filename}", "EntryNotFound", headers={"X-Repo-Commit": sha})
        data = self.store.get_blob(oid)
        total = len(data)
        rng = self._parse_range(self.headers.get("Range"), total)
        start, end = rng if rng is not None else (0, total - 1)
        headers = {
            "Content-Type": "application/octet-stream",
            "Content-Length": str(end - start + 1 if total else 0),
            "ETag": f'"{oid}"',
            "X-Repo-Commit": sha,
            "Accept-Ranges": "bytes",
        }
        if rng is not None:
            headers["Content-Range"] = f"bytes {start}-{end}/{total}"
        self._send_head(206 if rng is not None else 200, headers)
        if self.command == "GET" and total:
            self.wfile.write(data[start : end + 1])


# --------------------------------------------------------------------------------------------- hub server


class HubServer(_BaseServer):
    """A minimal, thread-safe Hugging Face Hub on ``127.0.0.1``; see the module docstring for endpoints.

    ``root``: keep state (``state.json`` + content-addressed ``blobs/``) under this directory, so a new
    ``HubServer(root)`` on the same directory serves the same repos and commits; None keeps it in memory.
    Every commit's snapshot is kept: old shas still resolve, ``main`` points to the latest commit.
    Commit shas are 40-hex, content-addressed (repo, tree, parent, message) and so unique per branch history.
    ``fail_status`` (also an attribute): answer every request with that status, e.g. 500 for a failing Hub.
    """

    _handler_cls = _HubHandler

    def __init__(self, root: str | os.PathLike | None = None, *, fail_status: int | None = None) -> None:
        self._store = _HubStore(Path(root) if root is not None else None)
        self.fail_status = fail_status  # answer every request with this HTTP status (a failing server)
        super().__init__()

    # -- direct (no HTTP) helpers for tests
    def create_repo(self, repo_id: str, *, repo_type: str = "dataset", private: bool = False) -> str:
        """Create ``repo_id`` if needed; returns the sha of ``main``."""
        if repo_type not in _REPO_TYPES:
            raise ValueError(f"invalid repo type: {repo_type}")
        repo, _ = self._store.create_repo(repo_type, repo_id, private)
        return self._store.resolve(repo, "main")

    def commit_files(
        self,
        repo_id: str,
        files: dict[str, bytes],
        *,
        repo_type: str = "dataset",
        revision: str = "main",
        commit_message: str | None = None,
        delete: list[str] = (),  # type: ignore[assignment]
    ) -> str:
        """Commit ``files`` (path -> bytes; and delete the paths in ``delete``) to ``revision`` in one commit,
        creating the repo if needed. Returns the new commit sha."""
        self.create_repo(repo_id, repo_type=repo_type)
        repo = self._store.get(repo_type, repo_id)
        ops: list[tuple[str, str, str | None]] = [("delete_file", _validate_repo_path(p), None) for p in delete]
        ops += [("add", _validate_repo_path(p), self._store.put_blob(bytes(d))) for p, d in files.items()]
        message = commit_message or f"Update {', '.join(sorted(files)) or 'files'}"
        return self._store.commit(repo, revision, ops, message)

    def add_file(
        self,
        repo_id: str,
        path: str,
        data: bytes,
        *,
        repo_type: str = "dataset",
        revision: str = "main",
        commit_message: str | None = None,
    ) -> str:
        """Commit one file (creating the repo if needed) and return the new commit sha."""
        message = commit_message or f"Add {path}"
        return self.commit_files(repo_id, {path: data}, repo_type=repo_type, revision=revision, commit_message=message)

    def head(self, repo_id: str, *, repo_type: str = "dataset", revision: str = "main") -> str:
        """The commit sha ``revision`` resolves to (KeyError if the repo or revision does not exist)."""
        try:
            repo = self._store.get(repo_type, repo_id)
            return self._store.resolve(repo, revision)
        except _HttpError as err:
            raise KeyError(err.message) from None

    def files(self, repo_id: str, *, repo_type: str = "dataset", revision: str = "main") -> dict[str, bytes]:
        """The full snapshot at ``revision``: path -> bytes."""
        sha = self.head(repo_id, repo_type=repo_type, revision=revision)
        commit = self._store.snapshot(self._store.get(repo_type, repo_id), sha)
        return {p: self._store.get_blob(oid) for p, oid in sorted(commit.files.items())}

    def repo_exists(self, repo_id: str, *, repo_type: str = "dataset") -> bool:
        with self._store.lock:
            return (repo_type, repo_id) in self._store.repos
