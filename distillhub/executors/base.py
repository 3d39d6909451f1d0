"""What an executor runs: :class:`Job`, and the :class:`Executor` protocol both executors implement.

A job is a module-level function and its arguments, so it can run in this process, in a worker
process, or on a Ray node. A job's result never depends on where it runs: every job carries its own
seeds (an evaluation chunk gets seeds derived from its cell's seed and its index), so the local and
the Ray executor give the same numbers for any number of workers, in any order of completion.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from distillhub.errors import DistillhubTypeError, InvalidArgumentError

__all__ = ["Executor", "Job", "check_jobs", "check_ray_address"]


@dataclass(frozen=True)
class Job:
    """One unit of work: ``fn(*results of needs, *args, **kwargs)``.

    ``needs`` are the indices of earlier jobs of the same run whose results come first in the call
    (a chain such as Table 2's encoder ladder: level 3 starts from level 4's run). ``num_cpus`` and
    ``num_gpus`` are what the job holds while it runs (Ray schedules by them). ``report``, if set, is
    the name of a keyword through which an in-process run may pass a ``Callable[[str], None]`` for
    progress text; executors that run the job elsewhere leave it out.
    """

    fn: Callable[..., Any]
    args: tuple = ()
    kwargs: dict[str, Any] = field(default_factory=dict)
    label: str = ""
    needs: tuple[int, ...] = ()
    num_cpus: float = 1.0
    num_gpus: float = 0.0
    report: str | None = None


@runtime_checkable
class Executor(Protocol):
    """Runs jobs and returns their results in the jobs' order (not the order they finish in)."""

    name: str

    def run(self, jobs: Sequence[Job], *, desc: str = "jobs", unit: str = "job", progress: bool = False,
            on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
        """Every job's result, by index. ``on_done(i, result)`` is called as each job finishes (so a caller
        can store results before the last one is in); a job that fails stops the run with its own error."""
        ...


def check_jobs(jobs: Sequence[Job]) -> None:
    """A job may only need jobs listed before it (so running them in order is always valid)."""
    for i, job in enumerate(jobs):
        bad = [n for n in job.needs if not 0 <= n < i]
        if bad:
            raise ValueError(f"job {i} ({job.label or job.fn.__name__}) needs jobs {bad}, which are not earlier jobs")


_HOST = r"(?:[A-Za-z0-9](?:[A-Za-z0-9._-]{0,252})|\[[0-9A-Fa-f:.]{2,45}\])"
_RAY_ADDRESS = re.compile(rf"(?:(?P<client>ray://)?(?P<host>{_HOST})(?::(?P<port>[0-9]{{1,5}}))?)")


def check_ray_address(address: str | None, *, flag: str = "--ray-address") -> str | None:
    """``address`` if Ray can be asked to connect to it: ``auto``, ``local``, ``HOST:PORT`` (a cluster's GCS) or
    ``ray://HOST:PORT`` (Ray Client); anything else (``bogus://x:1``, a port of 70000) is refused in one line
    before Ray is imported, rather than with Ray's own traceback."""
    if address is None:
        return None
    if not isinstance(address, str):
        raise DistillhubTypeError(f"{flag} must be a string such as auto or ray://HOST:10001, got "
                                  f"{type(address).__name__}", argument=flag)
    m = _RAY_ADDRESS.fullmatch(address)
    port = m.group("port") if m else None
    if address in ("auto", "local") or (m and (port is None or 1 <= int(port) <= 65535)
                                        and (port is not None or m.group("client"))):
        return address
    raise InvalidArgumentError(f"{flag} `{address}` is no Ray address: use auto (the cluster this machine "
                               "belongs to), HOST:PORT (its head, e.g. 10.0.0.5:6379) or ray://HOST:10001 (Ray Client)",
                               argument=flag)
