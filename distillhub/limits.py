"""What distillhub will allocate, and the checks of sizes and arguments made before anything is built.

A few bytes can declare gigabytes: a 2 KB legacy ``.pt`` whose stride-0 (expanded) tensors stand for
64 GB, ``--agents 100000000``, a learner of width 10^9. Every size a file or a caller declares is
checked here *before* it is materialised, and work whose estimate is above the memory limit is
refused with the estimate and the limit, instead of growing until the kernel kills the process.

The limit is ``DISTILLHUB_MEMORY_LIMIT`` (``16G``, ``512MiB``, ``2e9`` bytes) or, by default, half of
this machine's physical memory; :func:`memory_limit_of` sets it for a block of code (the CLI's
``--memory-limit`` does, for one command). The estimates are deliberately rough upper bounds of the
big allocations (learner parameters and their gradients, the episodes' states, activations); they do
not have to be exact to tell 64 GB from 64 MB.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
from collections.abc import Iterator
from contextvars import ContextVar
from typing import Any

from distillhub.constants import MEMORY_LIMIT, env
from distillhub.errors import InvalidArgumentError, MemoryLimitError

__all__ = [
    "MAX_DEPTH", "MAX_GRID_VALUES", "MAX_INDEX_CARDS", "MAX_INNER_LR", "MAX_K", "MAX_NAME_BYTES", "MAX_NODES",
    "MAX_TEXT_BYTES", "check_count", "check_device", "check_inner_lr", "check_memory", "check_name", "check_seed",
    "format_bytes", "memory_limit", "memory_limit_of", "parse_size",
]

MAX_K = 65_536
"""Most instances a dataset may hold. Distilled datasets are single batches of a few instances (the
paper's largest has 512); a file declaring more is malformed, whatever its bytes would fit."""

MAX_GRID_VALUES = 1024
"""Most values one axis of an architecture grid may take (``L=0..1000000`` would be a million cells)."""

MAX_NAME_BYTES = 255
"""Longest file or folder name most file systems store (ext4, XFS, APFS, NTFS)."""

MAX_TEXT_BYTES = 1 << 20
"""Largest YAML or JSON text distillhub parses (a card, an index card, a search space, an experiment
definition): the largest card shipped is a few KB; a 20 MB front matter would take a YAML parser 40 s."""

MAX_PREVIEW_BYTES = 16 << 20
"""The largest ``preview.png`` a pull downloads (a card's picture is tens of KB; a bigger file under that name is
refused before its bytes are fetched, and the dataset pulls without it)."""

MAX_DEPTH = 64
"""Deepest nesting of mappings and lists a parsed text may have (a card nests 4 levels; 20,000 would
exhaust Python's stack)."""

MAX_NODES = 200_000
"""Most values (scalars, mappings, lists, with YAML aliases expanded) a parsed text may hold."""

MAX_INDEX_CARDS = 10_000
"""Most cards an index folder may hold (the project's has a few dozen)."""

MAX_INNER_LR = 1e4
"""Largest inner learning rate a dataset may carry. PPMO keeps it at least 1e-6 and the published datasets'
are 0.1 to 20; a step of 10^4 on the MSE already throws a learner's weights far outside any useful range."""

ENV_VAR = MEMORY_LIMIT
_LIMIT: ContextVar[int | None] = ContextVar("distillhub_memory_limit", default=None)
_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "kib": 2**10, "m": 10**6, "mb": 10**6, "mib": 2**20,
          "g": 10**9, "gb": 10**9, "gib": 2**30, "t": 10**12, "tb": 10**12, "tib": 2**40}


def parse_size(text: str | float, *, what: str = "memory limit") -> int:
    """Bytes from ``16G``, ``512MiB``, ``1.5e9`` or ``4096`` (k/M/G/T are powers of 1000, KiB/MiB/... of 1024)."""
    if isinstance(text, bool):
        raise InvalidArgumentError(f"{what} must be a size such as 8G or 512MiB, got {text!r}", argument=what)
    if isinstance(text, (int, float)):
        value, unit = float(text), ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
        if not m or m.group(2).lower() not in _UNITS:
            raise InvalidArgumentError(f"{what} must be a size such as 8G, 512MiB or 2e9 (bytes), got `{text}`",
                                       argument=what)
        value, unit = float(m.group(1)), m.group(2).lower()
    size = value * _UNITS[unit]
    if not math.isfinite(size) or size < 1:
        raise InvalidArgumentError(f"{what} must be a positive size, got `{text}`", argument=what)
    return int(size)


def format_bytes(n: float) -> str:
    """``12.3 GB`` (powers of 1000; ``4.0e+19 bytes`` beyond petabytes)."""
    if n >= 1e18:
        return f"{n:.1e} bytes"
    for unit, scale in (("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not on this platform
        return None


def memory_limit() -> tuple[int, str]:
    """The limit in bytes and where it comes from (for messages): :func:`memory_limit_of`, else
    ``DISTILLHUB_MEMORY_LIMIT``, else half of the physical memory (8 GB where that is unknown)."""
    scoped = _LIMIT.get()
    if scoped is not None:
        return scoped, "--memory-limit"
    value = env(ENV_VAR)
    if value:
        return parse_size(value, what=ENV_VAR), ENV_VAR
    total = _physical_memory()
    if total is None:
        return 8 * 10**9, f"a default of 8 GB; set {ENV_VAR} to change it"
    return total // 2, f"half of this machine's {format_bytes(total)}; set {ENV_VAR} or --memory-limit to change it"


@contextlib.contextmanager
def memory_limit_of(limit: int | str | None) -> Iterator[None]:
    """Use ``limit`` (bytes, or a size such as ``16G``) as the memory limit inside the block
    (``None``: leave it as it is)."""
    if limit is None:
        yield
        return
    token = _LIMIT.set(parse_size(limit))
    try:
        yield
    finally:
        _LIMIT.reset(token)


def check_memory(needed: float, what: str, *, fix: str = "ask for less") -> None:
    """Refuse ``what`` (``"this cell (2 learners x 100000000 episodes)"``) if ``needed`` bytes exceed the
    limit; ``fix`` ends the message."""
    limit, source = memory_limit()
    if needed > limit:
        raise MemoryLimitError(
            f"{what} needs about {format_bytes(needed)} of memory, above the limit of {format_bytes(limit)} "
            f"({source}); {fix}", needed=int(min(needed, 2**63 - 1)), limit=limit,
        )


def check_count(value: Any, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum``; a bool, a float such as 2.5 or a string is refused."""
    ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok and hasattr(value, "__index__") and not isinstance(value, bool):  # numpy and torch integers
        try:
            value, ok = int(value.__index__()), True
        except TypeError:
            ok = False
    if not ok or value < minimum:
        need = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise InvalidArgumentError(f"{name} must be {need}, got {value!r}", argument=name)
    return int(value)


def check_seed(seed: Any, name: str = "seed") -> int:
    """A seed: an integer in [0, 2**64)."""
    seed = check_count(seed, name, minimum=0)
    if seed >= 2**64:
        raise InvalidArgumentError(f"{name} must be below 2**64, got {seed}", argument=name)
    return seed


def check_device(device: Any):
    """A ``torch.device`` for ``cpu``, ``cuda``, ``cuda:N`` or ``auto``/None (CUDA when present), or a
    one-line error saying which are available."""
    import torch

    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    usage = "use cpu, cuda, cuda:N or auto"
    try:
        dev = device if isinstance(device, torch.device) else torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise InvalidArgumentError(f"unknown device `{device}`: {usage}", argument="device") from None
    if dev.type not in ("cpu", "cuda"):
        raise InvalidArgumentError(f"device `{device}` is not supported: {usage}", argument="device")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise InvalidArgumentError(f"device `{device}` was requested but no CUDA device is available; "
                                       "use --device cpu", argument="device")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InvalidArgumentError(f"device `{device}`: this machine has {torch.cuda.device_count()} CUDA "
                                       f"device(s), cuda:0 to cuda:{torch.cuda.device_count() - 1}", argument="device")
    return dev


def check_inner_lr(value: Any, what: str = "inner lr") -> float:
    """A dataset's inner learning rate as a float: a real number (not a bool, not a string), finite, > 0 and at
    most :data:`MAX_INNER_LR`; one-element tensors and arrays are read as their value."""
    if hasattr(value, "numel") and hasattr(value, "dtype"):  # a torch tensor
        import torch

        if value.numel() != 1 or value.dtype == torch.bool or value.is_complex():
            shown = f"a {value.dtype} tensor of shape {list(value.shape)}"
            raise InvalidArgumentError(f"{what} must be one real number, got {shown}", argument=what)
        value = value.item()
    elif hasattr(value, "item") and hasattr(value, "dtype") and getattr(value, "size", 1) == 1:  # numpy
        if str(value.dtype) == "bool":
            raise InvalidArgumentError(f"{what} must be a number, got a boolean", argument=what)
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidArgumentError(f"{what} must be a number, got {type(value).__name__} {str(value)[:40]!r}",
                                   argument=what)
    lr = float(value)
    if not math.isfinite(lr) or not 0 < lr <= MAX_INNER_LR:
        raise InvalidArgumentError(f"{what} must be a finite number in (0, {MAX_INNER_LR:g}], got {lr!r}: one SGD step "
                                   "of that size cannot train a learner", argument=what)
    return lr


def check_name(name: str, what: str) -> str:
    """A name that becomes one file or folder name: at most 255 bytes, no NUL, no ``/``-only nonsense."""
    if not isinstance(name, str) or not name.strip():
        raise InvalidArgumentError(f"{what} is empty", argument=what)
    if "\0" in name:
        raise InvalidArgumentError(f"{what} contains a NUL character", argument=what)
    longest = max((len(part.encode("utf-8", "surrogateescape")) for part in name.split("/")), default=0)
    if longest > MAX_NAME_BYTES:
        raise InvalidArgumentError(f"{what} `{name[:40]}…` has a part of {longest} bytes; file systems store "
                                   f"names of at most {MAX_NAME_BYTES}", argument=what)
    return name
