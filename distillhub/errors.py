"""Every error distillhub raises on purpose.

One base class, :class:`DistillhubError`; each subclass also inherits the built-in exception a
caller would naturally catch (``FileNotFoundError``, ``ValueError``), so ``except ValueError``
keeps working. The CLI turns any of them into one line and exit code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "ChecksumError",
    "DatasetNotFoundError",
    "DistillhubError",
    "InvalidArgumentError",
    "InvalidDatasetError",
    "InvalidModelError",
    "InvalidSettingsError",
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
]


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """Return ``" (did you mean `x`?)"`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.5)
    return f" (did you mean `{close[0]}`?)" if close else ""


# control characters a message may carry from a file (a key named "\n", an ANSI escape) -> visible escapes
_CONTROL = {c: f"\\x{c:02x}" for c in (*range(32), 127) if c != 9} | {10: "\\n", 13: "\\r"}


def one_line(text: str) -> str:
    """``text`` with its control characters (newlines included) shown as escapes: one terminal line."""
    return text.translate(_CONTROL)


class DistillhubError(Exception):
    """Base class of every error raised by distillhub on purpose. The message is always one line:
    control characters that came from user data (a tensor named ``"\\n"``) are shown as escapes."""

    def __init__(self, *args) -> None:
        if args and isinstance(args[0], str):
            args = (one_line(args[0]), *args[1:])
        super().__init__(*args)


class DatasetNotFoundError(DistillhubError, FileNotFoundError):
    """A dataset name or path that resolves to nothing."""

    def __init__(self, message: str, *, name: str | None = None) -> None:
        super().__init__(message)
        self.name = name

    def __str__(self) -> str:  # FileNotFoundError would otherwise format (errno, strerror)
        return self.args[0]


class InvalidDatasetError(DistillhubError, ValueError):
    """A dataset whose tensors or card are malformed or do not fit its task; ``field`` names the culprit."""

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class UnsafeFileError(DistillhubError, ValueError):
    """A file that could only be loaded by executing pickled code."""


class UnknownNameError(DistillhubError, ValueError):
    """An unknown distribution, task, experiment or other registered name."""

    def __init__(self, kind: str, name: str, candidates: Iterable[str]) -> None:
        candidates = sorted(candidates)
        super().__init__(
            f"unknown {kind} `{name}`{did_you_mean(name, candidates)}; known: {', '.join(candidates)}"
        )
        self.name = name


class ChecksumError(DistillhubError, ValueError):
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


class InvalidSpecError(DistillhubError, ValueError):
    """A malformed learner spec, architecture grid or other textual specification."""


class InvalidArgumentError(DistillhubError, ValueError):
    """An argument out of its range or of the wrong type (a count, a seed, a device); ``argument`` names it."""

    def __init__(self, message: str, *, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class InvalidModelError(DistillhubError, ValueError):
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


class InvalidSettingsError(DistillhubError, ValueError):
    """A setting out of its range (a budget of zero steps, a negative learning rate); the message names it."""


class UnsupportedTaskError(DistillhubError, ValueError):
    """A task an operation has no implementation for (e.g. no batched RL trainer for ground truth)."""
