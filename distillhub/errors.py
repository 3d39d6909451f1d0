"""Every error distillhub raises on purpose.

One base class, :class:`DistillhubError`; each subclass also inherits the built-in exception a
caller would naturally catch (``FileNotFoundError``, ``ValueError``), so ``except ValueError``
keeps working. The CLI turns any of them into one line and exit code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "MAX_MESSAGE_CHARS",
    "ChecksumError",
    "DatasetNotFoundError",
    "DistillhubError",
    "DistillhubTypeError",
    "DistillhubValueError",
    "GroundTruthNotCachedError",
    "InputBoundError",
    "InvalidArgumentError",
    "InvalidArgumentTypeError",
    "InvalidDatasetError",
    "InvalidModelError",
    "InvalidNameError",
    "InvalidSettingsError",
    "InvalidSettingsTypeError",
    "InvalidSpecError",
    "MemoryLimitError",
    "OutputExistsError",
    "OutputPathError",
    "RunNotFoundError",
    "SourceUnavailableError",
    "UnknownNameError",
    "UnsafeFileError",
    "UnsupportedTaskError",
    "did_you_mean",
    "one_line",
    "path_kind",
    "strip_control",
]


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """Return ``" (did you mean `x`?)"`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.5)
    return f" (did you mean `{close[0]}`?)" if close else ""


MAX_MESSAGE_CHARS = 2000
"""Longest error line distillhub prints: a message that quotes a file (a mapping of 20,000 keys, a 200 KB
name) is cut in the middle, keeping its start (what is wrong) and its end (the fix)."""

# control characters a message may carry from a file (a key named "\n", an ANSI escape) -> visible escapes
_CONTROL = {c: f"\\x{c:02x}" for c in (*range(32), 127) if c != 9} | {10: "\\n", 13: "\\r"}
# characters a terminal shows as nothing, or that reorder what follows (a byte-order mark, zero-width spaces,
# bidirectional overrides, C1 controls): named, so `lambda` and `\ufefflambda` do not look the same
_INVISIBLE = ({c: f"<U+{c:04X}>" for c in (*range(0x80, 0xA0), *range(0x200B, 0x2010), 0x2028, 0x2029,
                                            *range(0x202A, 0x202F), *range(0x2060, 0x2065), *range(0x2066, 0x206A))}
              | {0xFEFF: "<BOM U+FEFF>"})
_ESCAPES = _CONTROL | _INVISIBLE
_STRIP = dict.fromkeys([*_CONTROL, *_INVISIBLE, 9])


def one_line(text: str, *, limit: int = MAX_MESSAGE_CHARS) -> str:
    """``text`` as one bounded terminal line: control and invisible characters (newlines, ANSI escapes, a
    byte-order mark) shown as escapes, and at most ``limit`` characters (the middle cut, saying how much)."""
    text = str(text).translate(_ESCAPES)
    if len(text) <= limit:
        return text
    tail = min(300, limit // 4)
    head = max(0, limit - tail - 40)
    return f"{text[:head]} … [{len(text) - head - tail} characters left out] … {text[len(text) - tail:]}"


def strip_control(text: str) -> str:
    """``text`` without control or invisible characters (tabs included): what a name, a title or a URL from a
    file or a flag may hold before it is printed, stored in a card or used in a file name."""
    return str(text).translate(_STRIP)


def path_kind(path) -> str:
    """What is at ``path``, for messages: ``a file``, ``a folder``, ``a FIFO (named pipe)``, ``a character
    device``, ``a block device``, ``a socket``, ``a broken symbolic link`` or ``nothing``."""
    import os
    import stat

    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        try:
            return "a broken symbolic link" if os.path.islink(path) else "nothing"
        except (OSError, ValueError):
            return "nothing"
    for test, what in ((stat.S_ISREG, "a file"), (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return what
    return "not a file"


class DistillhubError(Exception):
    """Base class of every error raised by distillhub on purpose. The message is always one bounded line
    (:func:`one_line`): control characters that came from user data (a tensor named ``"\\n"``) are shown as
    escapes, and a message quoting a huge file is cut to :data:`MAX_MESSAGE_CHARS`."""

    def __init__(self, *args) -> None:
        if args and isinstance(args[0], str):
            args = (one_line(args[0]), *args[1:])
        super().__init__(*args)


class DistillhubValueError(DistillhubError, ValueError):
    """A value distillhub cannot use (out of its range, malformed, contradicting another); ``except ValueError``
    catches it. The more specific kinds below (a spec, a setting, an argument, a dataset) subclass it."""


class DistillhubTypeError(DistillhubError, TypeError):
    """An argument of the wrong type (a string where a model belongs, a float where a count does);
    ``argument`` names it. ``except TypeError`` catches it."""

    def __init__(self, message: str, *, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class DatasetNotFoundError(DistillhubError, FileNotFoundError):
    """A dataset name or path that resolves to nothing."""

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(message)
        self.name = name

    def __str__(self) -> str:  # FileNotFoundError would otherwise format (errno, strerror)
        return self.args[0]


class GroundTruthNotCachedError(DistillhubError, FileNotFoundError):
    """Ground truth asked for only from the cache (a tabular benchmark built from a study) that is not there;
    ``study`` names the study whose run writes it, ``missing`` counts the (architecture, seed) entries absent."""

    def __init__(self, message: str, *, study: str | None = None, missing: int = 0) -> None:
        super().__init__(message)
        self.study, self.missing = study, missing

    def __str__(self) -> str:  # FileNotFoundError would otherwise format (errno, strerror)
        return self.args[0]


class InvalidDatasetError(DistillhubValueError):
    """A dataset whose tensors or card are malformed or do not fit its task; ``field`` names the culprit."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class UnsafeFileError(DistillhubValueError):
    """A file that could only be loaded by executing pickled code."""


class UnknownNameError(DistillhubValueError):
    """An unknown distribution, task, experiment or other registered name."""

    def __init__(self, kind: str, name: str, candidates: Iterable[str]) -> None:
        candidates = sorted(candidates)
        super().__init__(
            f"unknown {kind} `{name}`{did_you_mean(name, candidates)}; known: {', '.join(candidates)}"
        )
        self.name = name


class ChecksumError(DistillhubValueError):
    """A downloaded or cached file whose sha256 is not the one its card promises."""

    def __init__(self, path: str, expected: str, actual: str, *, message: str | None = None) -> None:
        super().__init__(message or f"checksum mismatch for {path}: expected sha256 {expected}, got {actual}; "
                         "nothing was cached")
        self.path, self.expected, self.actual = path, expected, actual


class OutputExistsError(DistillhubError, FileExistsError):
    """An output path that holds something distillhub will not overwrite; ``path`` names it."""

    def __init__(self, message: str, *, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:  # FileExistsError would otherwise format (errno, strerror)
        return self.args[0]


class SourceUnavailableError(DistillhubError, ConnectionError):
    """A source (server, mirror, folder) that cannot be reached or does not hold the file."""


class InvalidSpecError(DistillhubValueError):
    """A malformed learner spec, architecture grid or other textual specification."""


class InvalidArgumentError(DistillhubValueError):
    """An argument out of its range or of the wrong type (a count, a seed, a device); ``argument`` names it."""

    def __init__(self, message: str, *, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class InvalidArgumentTypeError(InvalidArgumentError, DistillhubTypeError):
    """An argument of the wrong type where a value of a range is expected (``n_learners=2.5``, ``load(3)``): both
    an :class:`InvalidArgumentError` (a ``ValueError``, as such arguments always were) and a ``TypeError``."""


class InvalidModelError(DistillhubValueError):
    """A user's ``torch.nn.Module`` that cannot be trained or scored as asked (its input size, output
    type, dtype or layers); the message names the problem and the fix."""


class MemoryLimitError(DistillhubError, MemoryError):
    """Work whose estimated memory is above the limit (``distillhub.limits``), refused before anything
    is allocated; ``needed`` and ``limit`` are in bytes."""

    def __init__(self, message: str, *, needed: int, limit: int) -> None:
        super().__init__(message)
        self.needed, self.limit = needed, limit


class OutputPathError(DistillhubError, OSError):
    """An output file that cannot be written there (missing or read-only folder); ``path`` names it."""

    def __init__(self, message: str, *, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:  # OSError would otherwise format (errno, strerror)
        return self.args[0]


class RunNotFoundError(DistillhubError, FileNotFoundError):
    """A run folder (or saved results) that is missing or holds no curves; ``path`` names it."""

    def __init__(self, message: str, *, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:
        return self.args[0]


class InvalidSettingsError(DistillhubValueError):
    """A setting out of its range (a budget of zero steps, a negative learning rate); the message names it."""


class InvalidSettingsTypeError(InvalidSettingsError, DistillhubTypeError):
    """A setting of the wrong type (a string where a learning rate belongs): an :class:`InvalidSettingsError`
    (a ``ValueError``) and a ``TypeError``."""


class UnsupportedTaskError(DistillhubValueError):
    """A task an operation has no implementation for (e.g. no batched RL trainer for ground truth)."""


class InvalidNameError(InvalidArgumentError):
    """A dataset name or reference that does not name one dataset exactly (an empty version after ``@``, an
    empty or ``..`` part, a control character); ``name`` carries what was given."""

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(message, argument="name")
        self.name = name


class InputBoundError(DistillhubValueError):
    """A file or text distillhub will not parse: above its size bound, nested deeper than its depth bound, or not
    valid YAML/JSON (``distillhub.safeload``); ``where`` names it."""

    def __init__(self, message: str, *, where: str | None = None) -> None:
        super().__init__(message)
        self.where = where
