"""The Ray executor: jobs as Ray tasks on a local or existing cluster, gathered with ``ray.wait``.

Large arguments (a dataset, a cell's plan) are put in Ray's object store once per run and shared by
every job that takes them. Each task holds ``num_cpus`` CPUs (and ``num_gpus`` GPUs) and runs torch on
that many threads. A task whose worker dies (killed, out of memory, a lost node) is retried by Ray up to
``max_retries`` times; since a job's seeds are its own, the retried job gives the same result. A job
that raises an error is not retried: the error is the job's, and it ends the run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from tqdm.auto import tqdm

from distillhub.constants import RAY_ADDRESS, env
from distillhub.errors import DistillhubError, one_line
from distillhub.executors.base import Job, check_jobs, check_ray_address

__all__ = ["RayExecutor", "require_ray"]

INSTALL = 'pip install "distillhub[ray]"'


def require_ray():
    """The ``ray`` module, or one line saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise DistillhubError(f"--executor ray needs Ray, which is not installed ({e.msg}): {INSTALL}") from None
    return ray


class RayExecutor:
    """Jobs as Ray tasks. ``address`` is a running cluster's (``auto``, ``ray://host:10001``; default:
    ``RAY_ADDRESS`` if set); without one, a local Ray with ``num_cpus`` CPUs (default: all) is started
    and shut down with the executor. Ray already running in this process (``ray.init`` by the caller) is
    used as it is."""

    name = "ray"

    def __init__(self, address: str | None = None, *, num_cpus: int | None = None, max_retries: int = 3):
        address = check_ray_address(address or None) or check_ray_address(env(RAY_ADDRESS) or None, flag="RAY_ADDRESS")
        ray = require_ray()
        self.ray = ray
        self.max_retries = max_retries
        self._owned = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address:
                kwargs["address"] = address
            else:
                kwargs["num_cpus"] = num_cpus
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:  # Ray's own: one line, no traceback
                why = one_line(str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__, limit=300)
                where = f"the Ray cluster at `{address}`" if address else "a local Ray"
                raise DistillhubError(f"cannot start or reach {where} ({why}): start one with `ray start --head`, "
                                      "or drop --ray-address for a local Ray") from None
            self._owned = True
        self._remote: dict[tuple[Callable, float, float], Any] = {}

    def __repr__(self) -> str:
        return f"RayExecutor(cpus={self.workers})"

    @property
    def workers(self) -> int:
        return int(self.ray.cluster_resources().get("CPU", 0))

    def shutdown(self) -> None:
        if self._owned and self.ray.is_initialized():
            self.ray.shutdown()
        self._owned = False

    def _task(self, fn: Callable, num_cpus: float, num_gpus: float):
        key = (fn, num_cpus, num_gpus)
        if key not in self._remote:
            self._remote[key] = self.ray.remote(_call).options(
                num_cpus=num_cpus, num_gpus=num_gpus, max_retries=self.max_retries, retry_exceptions=False,
                name=getattr(fn, "__name__", "job"))
        return self._remote[key]

    def run(self, jobs: Sequence[Job], *, desc: str = "jobs", unit: str = "job", progress: bool = False,
            on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
        check_jobs(jobs)
        ray = self.ray
        stored: dict[int, Any] = {}

        def shared(value: Any) -> Any:  # one object-store copy per argument object per run
            if value is None or isinstance(value, (bool, int, float, str, bytes)):
                return value
            if id(value) not in stored:
                stored[id(value)] = (ray.put(value), value)  # keep value alive: its id stays its own
            return stored[id(value)][0]

        refs: list[Any] = []
        for job in jobs:
            threads = max(1, int(job.num_cpus))
            args = [refs[n] for n in job.needs] + [shared(a) for a in job.args]
            kwargs = {k: shared(v) for k, v in job.kwargs.items()}
            refs.append(self._task(job.fn, job.num_cpus, job.num_gpus).remote(job.fn, threads, *args, **kwargs))
        pending = {ref: i for i, ref in enumerate(refs)}
        results: dict[int, Any] = {}
        bar = tqdm(total=len(jobs), desc=f"{desc} (ray)", unit=unit, disable=not progress, dynamic_ncols=True,
                   leave=False)
        try:
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    i = pending.pop(ref)
                    results[i] = _get(ray, ref)
                    bar.update(1)
                    if on_done is not None:
                        on_done(i, results[i])
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            bar.close()
        return [results[i] for i in range(len(jobs))]


def _call(fn: Callable, threads: int, *args: Any, **kwargs: Any) -> Any:
    """Run ``fn`` on ``threads`` torch threads (a Ray worker is a process of its own)."""
    import torch

    torch.set_num_threads(threads)
    return fn(*args, **kwargs)


def _get(ray, ref) -> Any:
    """A task's result; a task's own error is raised as itself, not wrapped in Ray's."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as e:
        cause = getattr(e, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise
