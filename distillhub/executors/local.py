"""The local executor: jobs in this process, one after another, in worker processes, or both at once
(``auto``: this process and one helper process per other free core, the command line's default)."""

from __future__ import annotations

import atexit
import os
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Literal

from tqdm.auto import tqdm

from distillhub.executors.base import Job, check_jobs

__all__ = ["LocalExecutor"]


class LocalExecutor:
    """Runs jobs here. ``processes=1`` (the default) runs them in this process in order, with progress
    text from each job; ``processes=N`` runs up to N jobs at once, in this process and N - 1 helper
    processes, each job on one torch thread (what Ray's workers do too), for a machine with N free cores.
    The helpers are the warm ones ``auto`` keeps (below), so ``--workers 2`` costs no process start after
    the first run. Jobs with ``needs`` (a ladder) run in N fresh spawned processes instead, each job
    waiting for the jobs it needs.

    ``processes="auto"`` (the ``distillhub`` command's default for evaluation) runs jobs in this process
    *and* in one helper process per other core this process may use (``os.sched_getaffinity``), each
    taking the next job as it finishes one. Every job runs on one torch thread wherever it runs, so the
    results are the same bits as in this process alone, on any machine and under any load: the speed-up
    comes from processes, which do not wait on each other, instead of threads, which meet at a barrier
    after every small op and so lose 2-3x when another program holds a core. The helpers are started once
    (their start overlaps this process's first job) and kept for later runs of this process; a run with
    one job, or jobs that need each other, runs in this process.
    """

    name = "local"

    def __init__(self, processes: int | Literal["auto"] = 1):
        if processes != "auto" and (not isinstance(processes, int) or isinstance(processes, bool) or processes < 1):
            raise ValueError(f"processes must be a positive integer or 'auto', got {processes!r}")
        self.processes = processes

    def __repr__(self) -> str:
        return f"LocalExecutor(processes={self.processes})"

    def run(self, jobs: Sequence[Job], *, desc: str = "jobs", unit: str = "job", progress: bool = False,
            on_done: Callable[[int, Any], None] | None = None) -> list[Any]:
        check_jobs(jobs)
        bar = tqdm(total=len(jobs), desc=desc, unit=unit, disable=not progress, dynamic_ncols=True, leave=False)
        try:
            workers = usable_cores() if self.processes == "auto" else self.processes
            helpers = min(len(jobs), workers) - 1
            if helpers < 1:
                return self._in_process(jobs, bar, on_done)
            if any(job.needs for job in jobs):  # a ladder: each job in a fresh process (auto: here, in order)
                if self.processes == "auto":
                    return self._in_process(jobs, bar, on_done)
                return self._in_workers(jobs, bar, on_done, workers)
            return self._shared(jobs, bar, on_done, helpers)
        finally:
            bar.close()

    def _in_process(self, jobs: Sequence[Job], bar, on_done) -> list[Any]:
        results: list[Any] = []
        for i, job in enumerate(jobs):
            results.append(_run_here(job, [results[n] for n in job.needs], bar))
            bar.update(1)
            if on_done is not None:
                on_done(i, results[i])
        return results

    def _shared(self, jobs: Sequence[Job], bar, on_done, helpers: int) -> list[Any]:
        """This process and ``helpers`` helper processes take jobs from one queue until it is empty."""
        pool = _helper_pool(helpers)
        todo = deque(range(len(jobs)))
        lock = threading.Lock()
        stop, broken = threading.Event(), threading.Event()
        finished: queue.Queue = queue.Queue()  # (index, result, error) from the helpers' threads

        def take() -> int | None:
            with lock:
                return None if stop.is_set() or not todo else todo.popleft()

        def feed() -> None:  # one thread per helper: once it is up, hand it the next job, wait for it, repeat
            try:  # a job is only taken once a helper can start it, so no job waits on a helper still importing torch
                pool.submit(_ready, jobs[0].fn).result()  # or the modules the jobs' function lives in
            except BaseException:  # noqa: BLE001 - no helper (say, a __main__ that starts work on import): all here
                broken.set()
                return
            while (i := take()) is not None:
                try:
                    finished.put((i, pool.submit(jobs[i].fn, *jobs[i].args, **jobs[i].kwargs).result(), None))
                except BaseException as e:  # noqa: BLE001 - handed to the main thread, which raises it
                    finished.put((i, None, e))
                    return

        results: dict[int, Any] = {}

        def done(i: int, result: Any) -> None:
            results[i] = result
            bar.update(1)
            if on_done is not None:
                on_done(i, result)

        def drain(block: bool) -> None:
            while len(results) < len(jobs):
                try:
                    i, result, error = finished.get(block=block, timeout=0.2 if block else None)
                except queue.Empty:
                    return
                if error is not None:
                    if not _pool_broken(error):
                        raise error
                    with lock:  # a helper died (killed, out of memory): this process does its job
                        todo.appendleft(i)
                    _discard_pool()
                    continue
                done(i, result)

        feeders = [threading.Thread(target=feed, daemon=True, name=f"distillhub-helper-{n}") for n in range(helpers)]
        for t in feeders:
            t.start()
        try:
            while len(results) < len(jobs):
                i = take()
                if i is None:
                    drain(block=True)
                    if not any(t.is_alive() for t in feeders) and finished.empty() and len(results) < len(jobs):
                        with lock:
                            if not todo:
                                raise RuntimeError("a helper process's job was lost")  # cannot happen: feed() reports every job
                    continue
                done(i, _run_here(jobs[i], [], bar))
                drain(block=False)
        except BaseException:
            stop.set()
            # Ctrl-C, or an error here while a helper is mid-job: stop the helpers' jobs too, so the error comes
            # out at once and the process can exit (a kept helper would finish its job first); the next run
            # starts new helpers
            if not isinstance(sys.exc_info()[1], Exception) or any(t.is_alive() for t in feeders):
                _discard_pool(terminate=True)
            raise
        if broken.is_set():
            _discard_pool()
        return [results[i] for i in range(len(jobs))]

    def _in_workers(self, jobs: Sequence[Job], bar, on_done, processes: int) -> list[Any]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        results: dict[int, Any] = {}
        waiting = list(range(len(jobs)))
        start = time.perf_counter()
        with ProcessPoolExecutor(max_workers=min(processes, len(jobs)), mp_context=mp.get_context("spawn"),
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


def _run_here(job: Job, needed: list[Any], bar) -> Any:
    bar.set_postfix_str(job.label, refresh=False)
    kwargs = dict(job.kwargs)
    if job.report and not bar.disable:
        kwargs[job.report] = lambda text, label=job.label: bar.set_postfix_str(f"{label}: {text}", refresh=False)
    return job.fn(*needed, *job.args, **kwargs)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, which a container or ``taskset`` narrows)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _ready(fn: Callable[..., Any]) -> None:
    """Nothing: ``fn`` arrives by name, so unpickling it has imported its module (``distillhub.evaluate.core`` and
    what it imports, a second or so) before the helper is handed its first job, while this process works."""
    del fn


# The helper processes of ``processes="auto"``, kept between runs: a spawned process imports torch and the
# environments once (seconds), and then serves every later run of this process. They were started with
# this process's environment variables and working folder; if either changed since (a test's
# DISTILLHUB_CACHE, a changed MuJoCo backend), they are replaced, so a helper never computes with stale
# settings.
_HELPERS: dict[str, Any] = {}


def _helper_key(n: int) -> tuple:
    return n, os.getcwd(), tuple(sorted(os.environ.items())), tuple(sys.path)


def _helper_pool(n: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    key = _helper_key(n)
    if _HELPERS.get("key") != key:
        _discard_pool()
        _HELPERS["pool"] = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"), initializer=_one_thread)
        _HELPERS["key"] = key
    return _HELPERS["pool"]


def _discard_pool(terminate: bool = False) -> None:
    pool = _HELPERS.pop("pool", None)
    _HELPERS.pop("key", None)
    if pool is None:
        return
    if terminate:  # a helper mid-job would otherwise finish it before this process could exit
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)


def _pool_broken(error: BaseException) -> bool:
    from concurrent.futures.process import BrokenProcessPool

    return isinstance(error, BrokenProcessPool)


atexit.register(_discard_pool)
