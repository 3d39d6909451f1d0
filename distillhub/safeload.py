"""The one way distillhub reads YAML and JSON it did not write itself: bounded by design.

A card's front matter, an index card, a search space, an experiment definition, a cache entry's record:
every text that comes from a user or a file is read here, and each read has three bounds checked
*before* the parser builds anything:

- its size (:data:`~distillhub.limits.MAX_TEXT_BYTES` by default): a 20 MB front matter is refused at
  once, not parsed for 40 s; a file is refused from its size on disk, before it is read, and a FIFO or a
  device is refused from what it is, before anything blocks on it (:func:`read_text`);
- its nesting depth (:data:`~distillhub.limits.MAX_DEPTH`): a document nested 20,000 levels deep is one
  line, not a ``RecursionError`` and 3,000 lines of traceback;
- its number of values with YAML aliases expanded (:data:`~distillhub.limits.MAX_NODES`): ten aliases of
  ten aliases of ... ("billion laughs") are refused before a caller walks them.

YAML is checked on its event stream (the parser keeps its own stack, so any depth is safe to scan),
then loaded with the safe loader (libyaml's where installed); JSON's brackets are counted outside its
strings before ``json.loads`` runs. Every problem raises one exception, built by the caller's ``error``
(default :class:`~distillhub.errors.InputBoundError`), whose message names the input and the fix.
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import yaml

from distillhub.errors import InputBoundError
from distillhub.limits import MAX_DEPTH, MAX_NODES, MAX_TEXT_BYTES, format_bytes

__all__ = ["ErrorFactory", "load_json", "load_yaml", "read_bytes", "read_json", "read_text", "read_yaml"]

ErrorFactory = Callable[[str], Exception]
"""Builds the exception a caller raises for a message (``lambda m: InvalidDatasetError(m, field="card")``)."""

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser where installed: the same YAML, faster
_JSON_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)
_JSON_NOT_BRACKETS = re.compile(r"[^\[\]{}]+")


def _default_error(message: str) -> Exception:
    return InputBoundError(message)


def _kind(mode: int) -> str:
    return ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
            else "a character device" if stat.S_ISCHR(mode) else "a block device" if stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode) else "a special file")


def read_bytes(path: str | os.PathLike, *, what: str | None = None, max_bytes: int = MAX_TEXT_BYTES,
               kind: str = "text file", error: ErrorFactory = _default_error) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    The file is opened without blocking and checked on the open descriptor (no race with a swap): a
    folder, a FIFO, a device or a socket is refused for what it is, and a file larger than ``max_bytes``
    from its size, before anything is read."""
    where = what or str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        broken = os.path.islink(path)
        raise error(f"{where} is {'a broken symbolic link' if broken else 'missing'}") from None
    except IsADirectoryError:
        raise error(f"{where} is a folder, not a {kind}") from None
    except OSError as exc:
        raise error(f"{where} cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    try:
        st = os.fstat(fd)
    except OSError:
        os.close(fd)
        raise
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise error(f"{where} is {_kind(st.st_mode)}, not a regular file: pass the {kind} itself")
    with os.fdopen(fd, "rb") as f:
        size = st.st_size
        if size > max_bytes:
            raise error(f"{where} is {format_bytes(size)}, larger than any {kind} (at most {format_bytes(max_bytes)}): "
                        "is it the right file?")
        try:
            data = f.read(max_bytes + 1)
        except OSError as exc:
            raise error(f"{where} cannot be read ({exc.strerror or exc.__class__.__name__})") from None
    if len(data) > max_bytes:  # it grew while it was read
        raise error(f"{where} is larger than any {kind} (at most {format_bytes(max_bytes)}): is it the right file?")
    return data


def read_text(path: str | os.PathLike, *, what: str | None = None, max_bytes: int = MAX_TEXT_BYTES,
              kind: str = "text file", error: ErrorFactory = _default_error) -> str:
    """The UTF-8 text of the regular file ``path`` (a leading byte-order mark dropped), bounded as
    :func:`read_bytes` bounds it."""
    data = read_bytes(path, what=what, max_bytes=max_bytes, kind=kind, error=error)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{what or path} is not UTF-8 text (byte {exc.start} is {data[exc.start]:#04x}): "
                    f"save the {kind} as UTF-8") from None


def _check_size(text: Any, where: str, max_bytes: int, kind: str, error: ErrorFactory) -> str:
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise error(f"{where} is not UTF-8 text (byte {exc.start}): save the {kind} as UTF-8") from None
    if not isinstance(text, str):
        raise error(f"{where}: expected the text of a {kind}, got {type(text).__name__}")
    size = len(text) if len(text) * 4 <= max_bytes else len(text.encode("utf-8", "surrogatepass"))
    if size > max_bytes:
        raise error(f"{where} is {format_bytes(size)}, larger than any {kind} (at most {format_bytes(max_bytes)}): "
                    "is it the right file?")
    return text


def _check_events(events: Iterable[yaml.Event], where: str, max_depth: int, max_nodes: int, kind: str,
                  error: ErrorFactory) -> None:
    """Refuse a YAML event stream nested deeper than ``max_depth`` or holding more than ``max_nodes`` values
    once its aliases are expanded, as soon as either bound is passed (nothing is built). A collection's
    height counts its levels (a scalar's is 0); an alias stands for its anchor's values and height."""
    stack: list[list[Any]] = []  # open collections: [values so far (itself included), height, anchor]
    anchors: dict[str, tuple[int, int]] = {}  # anchor -> (values, height) of the node it names
    total = 0

    def count(values: int, height: int) -> None:
        nonlocal total
        total += values
        if total > max_nodes:
            raise error(f"{where} holds more than {max_nodes:,} values (YAML aliases expanded); a {kind} holds far "
                        "fewer: is it the right file?")
        if len(stack) + height > max_depth:
            raise error(_too_deep(where, max_depth, kind))

    def close(values: int, height: int) -> None:
        if stack:
            stack[-1][0] += values
            stack[-1][1] = max(stack[-1][1], height + 1)

    for ev in events:
        if isinstance(ev, yaml.CollectionStartEvent):
            count(1, 1)
            stack.append([1, 1, ev.anchor])
        elif isinstance(ev, yaml.CollectionEndEvent):
            values, height, anchor = stack.pop()
            if anchor is not None:
                anchors[anchor] = (values, height)
            close(values, height)
        elif isinstance(ev, (yaml.ScalarEvent, yaml.AliasEvent)):
            values, height = (1, 0) if isinstance(ev, yaml.ScalarEvent) else anchors.get(ev.anchor, (1, 0))
            count(values, height)  # an alias counts once per use: what a reader walking the value walks
            if isinstance(ev, yaml.ScalarEvent) and ev.anchor is not None:
                anchors[ev.anchor] = (1, 0)
            close(values, height)


def _too_deep(where: str, max_depth: int, kind: str) -> str:
    return (f"{where} is nested more than {max_depth} levels deep; a {kind} is a few levels of mappings and lists: "
            "is it the right file?")


def _yaml_problem(exc: yaml.YAMLError) -> str:
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or exc.__class__.__name__
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return f"{str(problem)[:200]}{at}"


def load_yaml(text: str | bytes, *, where: str = "YAML text", kind: str = "YAML document",
              max_bytes: int = MAX_TEXT_BYTES, max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES,
              error: ErrorFactory = _default_error) -> Any:
    """The value of one YAML document (safe tags only), within the size, depth and value bounds."""
    text = _check_size(text, where, max_bytes, kind, error)
    try:
        _check_events(yaml.parse(text, Loader=_Loader), where, max_depth, max_nodes, kind, error)
    except yaml.YAMLError as exc:
        if "nesting depth" in _yaml_problem(exc):  # libyaml's own bound (1,000) met while scanning ahead
            raise error(_too_deep(where, max_depth, kind)) from None
        raise error(f"{where} is not valid YAML ({_yaml_problem(exc)})") from None
    try:
        return yaml.load(text, Loader=_Loader)  # a safe loader: SafeLoader, or libyaml's CSafeLoader
    except yaml.YAMLError as exc:
        raise error(f"{where} is not valid YAML ({_yaml_problem(exc)})") from None
    except RecursionError:  # not reached within the depth bound; kept so that no traceback can escape
        raise error(f"{where} is nested too deeply to read") from None
    except (ValueError, OverflowError) as exc:  # an integer of 5,000 digits, a date out of range
        raise error(f"{where} holds a value YAML cannot represent here ({str(exc).splitlines()[0][:160]})") from None


def _json_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in a JSON text, counted outside its strings."""
    depth = deepest = 0
    for c in _JSON_NOT_BRACKETS.sub("", _JSON_STRINGS.sub("", text)):
        depth += 1 if c in "[{" else -1
        deepest = max(deepest, depth)
    return deepest


def load_json(text: str | bytes, *, where: str = "JSON text", kind: str = "JSON document",
              max_bytes: int = MAX_TEXT_BYTES, max_depth: int = MAX_DEPTH, error: ErrorFactory = _default_error) -> Any:
    """The value of a JSON text within the size and depth bounds."""
    text = _check_size(text, where, max_bytes, kind, error)
    if _json_depth(text) > max_depth:
        raise error(_too_deep(where, max_depth, kind))
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{where} is not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:  # not reached within the depth bound; kept so that no traceback can escape
        raise error(f"{where} is nested too deeply to read") from None
    except (ValueError, OverflowError) as exc:  # an integer of 5,000 digits
        raise error(f"{where} holds a value JSON cannot represent here ({str(exc).splitlines()[0][:160]})") from None


def read_yaml(path: str | os.PathLike, *, what: str | None = None, kind: str = "YAML file",
              max_bytes: int = MAX_TEXT_BYTES, error: ErrorFactory = _default_error) -> Any:
    """:func:`load_yaml` of the file ``path`` read by :func:`read_text`."""
    where = what or str(path)
    return load_yaml(read_text(path, what=where, max_bytes=max_bytes, kind=kind, error=error), where=where,
                     kind=kind, max_bytes=max_bytes, error=error)


def read_json(path: str | os.PathLike, *, what: str | None = None, kind: str = "JSON file",
              max_bytes: int = MAX_TEXT_BYTES, error: ErrorFactory = _default_error) -> Any:
    """:func:`load_json` of the file ``path`` read by :func:`read_text`."""
    where = what or str(Path(path))
    return load_json(read_text(path, what=where, max_bytes=max_bytes, kind=kind, error=error), where=where,
                     kind=kind, max_bytes=max_bytes, error=error)
