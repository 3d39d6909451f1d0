"""The local executor: jobs in this process, one after another (the default), or in worker processes."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from tqdm.auto import tqdm

from distillhub.executors.base import Job, check_jobs

__all__ = ["LocalExecutor"]


class LocalExecutor:
    """Runs jobs here. ``processes=1`` (the default) runs them in this process in order, with progress
    text from each job; ``processes=N`` runs up to N jobs at once in spawned worker processes, each on
    one torch thread (what Ray's workers do too), for a machine with N free cores. A job with ``needs``
    waits for the jobs it needs."""

    name = "local"

    def __init__(self, processes: int = 1):
        if not isinstance(processes, int) or processes < 1:
            raise ValueError(f"processes must be a positive integer, got {processes!r}")
        self.processes = processes

    def __repr__(self) -> str:
        return f"LocalExecutor(processes={self.processes})"

    def run(self, jobs: Sequence[Job], *, desc: str = "jobs", unit: str = "job", progress: bool = False,
            on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
        check_jobs(jobs)
        bar = tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress, dynamic_ncols=True, leave=False)
        try:
            if self.processes == 1 or len(jobs) <= 1:
                return self._in_process(jobs, bar, on_done)
            return self._in_workers(jobs, bar, on_done)
        finally:
            bar.close()

    def _in_process(self, jobs: Sequence[Job], bar, on_done) -> list[Any]:
        results: list[Any] = []
        for i, job in enumerate(jobs):
            bar.set_postfix_str(job.label, refresh=False)
            kwargs = dict(job.kwargs)
            if job.report and not bar.disable:
                kwargs[job.report] = lambda text, label=job.label: bar.set_postfix_str(f"{label}: {text}", refresh=False)
            results.append(job.fn(*(results[n] for n in job.needs), *job.args, **kwargs))
            bar.update(1)
            if on_done is not None:
                on_done(i, results[i])
        return results

    def _in_workers(self, jobs: Sequence[Job], bar, on_done) -> list[Any]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        results: dict[int, Any] = {}
        waiting = list(range(len(jobs)))
        start = time.perf_counter()
        with ProcessPoolExecutor(max_workers=min(self.processes, len(jobs)), mp_context=mp.get_context("spawn"),
                                 initializer=_one_thread) as pool:
            running: dict[Any, int] = {}
            try:
                while waiting or running:
                    for i in [i for i in waiting if all(n in results for n in jobs[i].needs)]:
                        job = jobs[i]
                        running[pool.submit(job.fn, *(results[n] for n in job.needs), *job.args, **job.kwargs)] = i
                        waiting.remove(i)
                    done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = running.pop(fut)
                        results[i] = fut.result()
                        bar.update(1)
                        bar.set_postfix_str(f"{len(results)}/{len(jobs)} done, {time.perf_counter() - start:.0f} s",
                                            refresh=False)
                        if on_done is not None:
                            on_done(i, results[i])
            except BaseException:
                for fut in running:
                    fut.cancel()
                raise
        return [results[i] for i in range(len(jobs))]


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)
