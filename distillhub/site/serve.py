"""Serving a built site on the loopback interface with the standard library's ``http.server``."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

from distillhub.errors import InvalidArgumentError

__all__ = ["HOST", "serve_site", "site_server"]

HOST = "127.0.0.1"
"""Only this machine can reach the server: the site is for looking at, not for publishing (README, "Catalogue")."""


class _Handler(SimpleHTTPRequestHandler):
    def end_headers(self) -> None:
        self.send_header("Cache-Control", "no-cache")  # a rebuilt site shows at once
        super().end_headers()


class _QuietHandler(_Handler):
    def log_message(self, format, *args) -> None:
        pass


def site_server(folder: str | os.PathLike, *, port: int = 8000, log: bool = True) -> ThreadingHTTPServer:
    """A server of ``folder`` on 127.0.0.1:``port`` (0: any free port; ``server.server_address`` says which), logging
    each request to stderr as ``python -m http.server`` does (not with ``log=False``)."""
    if not 0 <= port <= 65535:
        raise InvalidArgumentError(f"--port must be from 0 to 65535, got {port}", argument="--port")
    try:
        return ThreadingHTTPServer((HOST, port), partial(_Handler if log else _QuietHandler, directory=str(Path(folder))))
    except OSError as exc:
        raise InvalidArgumentError(f"cannot serve on {HOST}:{port} ({exc.strerror or exc}); pass another --port, or "
                                   "--port 0 for any free one", argument="--port") from None


def _stop(signum, frame) -> None:
    raise KeyboardInterrupt


def serve_site(folder: str | os.PathLike, *, port: int = 8000, announce: Callable[[str], None] = print) -> None:
    """Serve ``folder`` until interrupted (Ctrl-C, or SIGTERM in the main thread); ``announce`` gets its URL."""
    server = site_server(folder, port=port)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _stop)  # a supervisor's stop runs the callers' clean-up (a temporary build)
    host, bound = str(server.server_address[0]), server.server_address[1]
    try:
        announce(f"serving {folder} at http://{host}:{bound}/ (Ctrl-C stops)")
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
