"""Where jobs run: :class:`LocalExecutor` (the default) or :class:`RayExecutor` (a Ray cluster).

``eval``, ``table``, ``fidelity`` and multi-seed ``distill``/``rl`` build their work as :class:`Job`
lists and hand them to an executor; results are the same on either for the same seed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from distillhub.constants import RAY_ADDRESS, env
from distillhub.errors import DistillhubError, DistillhubTypeError
from distillhub.executors.base import Executor, Job, check_jobs, check_ray_address
from distillhub.executors.local import LocalExecutor

if TYPE_CHECKING:
    from distillhub.executors.rayexec import RayExecutor

__all__ = ["EXECUTORS", "Executor", "Job", "LocalExecutor", "RayExecutor", "check_jobs", "check_ray_address",
           "get_executor"]

EXECUTORS = ("local", "ray")

def get_executor(executor: str | Executor | None = None, *, address: str | None = None,
                 workers: int | None = None) -> Executor:
    """An executor by name (``local``, ``ray``) or as given. ``workers``: the local executor's processes
    (default 1: in this process), or the CPUs of a local Ray (default: all). ``address`` (or
    ``RAY_ADDRESS``) connects Ray to a running cluster; naming one implies ``ray``."""
    if executor is not None and not isinstance(executor, str):
        if not isinstance(executor, Executor):
            raise DistillhubTypeError(f"executor must be `local`, `ray` or an Executor, got {type(executor).__name__}",
                                      argument="executor")
        return executor
    check_ray_address(address or None)
    name = executor or ("ray" if address else "local")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise DistillhubError(f"--workers must be a positive integer, got {workers!r}")
    if name == "local":
        if address:
            raise DistillhubError("--ray-address is for --executor ray: drop it, or add --executor ray")
        return LocalExecutor(processes=workers or 1)
    if name == "ray":
        from distillhub.executors.rayexec import RayExecutor

        return RayExecutor(address or check_ray_address(env(RAY_ADDRESS) or None, flag="RAY_ADDRESS"), num_cpus=workers)
    raise DistillhubError(f"--executor must be one of {', '.join(EXECUTORS)}, got `{name}`")


def __getattr__(name: str):
    if name == "RayExecutor":
        from distillhub.executors.rayexec import RayExecutor

        return RayExecutor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
