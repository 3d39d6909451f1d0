"""Run bookkeeping shared by PPMO and PPO: checkpoints, curves (CSV + PNG), progress, provenance."""

from __future__ import annotations

import copy
import csv
import os
import platform
import signal
import subprocess
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from distillhub.errors import DistillhubError, path_kind

if TYPE_CHECKING:
    from distillhub.distill.protocols import Run

__all__ = [
    "PhaseClock",
    "announce_final",
    "code_version",
    "hardware",
    "load_checkpoint",
    "on_cpu",
    "plot_curves",
    "read_sessions",
    "save_checkpoint",
    "sigterm_as_interrupt",
    "write_curves",
    "write_run_summary",
]


class PhaseClock:
    """Wall seconds spent in named phases of one (meta-)epoch: ``with clock("t_rollout"): ...``; the
    totals (``seconds``) go into the curves, so a run shows where its time went."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, name: str):
        import time

        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = round(self.seconds.get(name, 0.0) + time.perf_counter() - t0, 4)


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write atomically (temporary file, then rename) so a kill never leaves half a checkpoint. Tensors are
    saved on the CPU (a run on a GPU writes what a CPU-only machine can load and resume)."""
    tmp = path.with_suffix(".tmp")
    torch.save(on_cpu(state), tmp)
    os.replace(tmp, path)


def on_cpu(obj: Any) -> Any:
    """``obj`` with every tensor in its dicts, lists and tuples on the CPU. What holds no tensor elsewhere is
    returned as it is (a CPU run saves the very objects it did before); a copied dict keeps its type and
    attributes (a module's ``state_dict`` keeps its ``_metadata``)."""
    if isinstance(obj, torch.Tensor):
        return obj.cpu()
    if isinstance(obj, dict):
        items = {k: on_cpu(v) for k, v in obj.items()}
        if all(items[k] is v for k, v in obj.items()):
            return obj
        out = copy.copy(obj)
        out.update(items)
        return out
    if isinstance(obj, (list, tuple)):
        moved = [on_cpu(v) for v in obj]
        return obj if all(a is b for a, b in zip(moved, obj)) else type(obj)(moved)
    return obj


def load_checkpoint(path: Path) -> dict[str, Any]:
    kind = path_kind(path)
    if kind == "nothing":
        raise DistillhubError(f"--resume: no checkpoint at {path}; start the run without --resume")
    if kind != "a file":
        raise DistillhubError(f"--resume: {path} is {kind}, not a checkpoint file; start a new run in another --out")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure means the checkpoint is unusable
        raise DistillhubError(f"--resume: checkpoint {path} is unreadable ({str(exc).splitlines()[0][:120]})") from None


def write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    keys = list(rows[0])
    for r in rows:
        keys += [k for k in r if k not in keys]
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def plot_curves(path: Path, rows: list[dict[str, Any]], *, x: str, title: str) -> None:
    """Training return, periodic evaluation score, losses and inner lr against ``x``. Drawn on a
    ``Figure`` with the Agg canvas, so no pyplot state or matplotlib backend changes."""
    from matplotlib.figure import Figure

    if not rows:
        return
    wanted = [("train_return", "eval_score"), ("pg_loss",), ("v_loss",), ("inner_lr", "entropy")]
    panels = [[k for k in p if any(k in r for r in rows)] for p in wanted]
    panels = [p for p in panels if p]
    fig = Figure(figsize=(8, 2.3 * len(panels)))
    axes = fig.subplots(len(panels), 1, sharex=True)
    axes = [axes] if len(panels) == 1 else list(axes)
    for ax, keys in zip(axes, panels):
        for k in keys:
            pts = [(r[x], r[k]) for r in rows if r.get(k) not in (None, "")]
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, ".-" if k == "eval_score" else "-", label=k, lw=1, ms=3)
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel(x)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def hardware(device: str | torch.device | None = None) -> str:
    """This machine for provenance: CPU (its model, vector unit and whether it computes bfloat16 natively,
    which decides Atari's ``--precision auto``), torch and its threads, and the GPU where ``device`` is one."""
    from distillhub.precision import fast_bfloat16

    cpu = [_cpu_model(), torch.backends.cpu.get_cpu_capability(),
           "native bfloat16" if fast_bfloat16("cpu") else "no native bfloat16"]
    text = (f"{platform.machine()} {os.cpu_count()} cores ({', '.join(c for c in cpu if c)}), torch {torch.__version__} "
            f"({torch.get_num_threads()} threads)")
    if device is not None and torch.device(device).type == "cuda":
        text += f", {torch.cuda.get_device_name(torch.device(device))} (CUDA {torch.version.cuda})"
    return text


def _cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; elsewhere what ``platform`` knows, maybe nothing)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def code_version() -> str:
    from distillhub.constants import version

    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5, check=False,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return version() + (f" (git {rev})" if rev else "")


@contextmanager
def sigterm_as_interrupt():
    """Treat SIGTERM like Ctrl-C so a terminated run still writes its checkpoint."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def drive(run: Run, *, total: int, desc: str, counter: str, step: Callable[[], dict[str, Any]],
          evaluate: Callable[[], float], postfix: Callable[[dict[str, Any]], dict[str, Any]], progress: bool) -> None:
    """The training loop PPMO and PPO share: budgets, periodic evaluation, progress, checkpoints.

    ``run`` is a :class:`distillhub.distill.protocols.Run` (settings ``s`` with the budgets, ``epoch``,
    ``elapsed``, ``history``, ``checkpoint()``, ``checkpoint_path``); ``step()`` does one (meta-)epoch
    and returns its curve row; ``evaluate()`` returns the periodic score; ``postfix(row)`` the progress
    bar's fields. Ctrl-C or SIGTERM writes a checkpoint and raises a :class:`DistillhubError` saying how
    to resume. With a ``time_budget_s`` the bar counts the budget's seconds (its ETA is the budget's, not
    that of ``total`` epochs the budget will never reach), and the epochs are among its fields. When the
    loop ends, the final evaluation that follows is announced (it may take minutes, and is not counted
    in the budget).
    """
    import time

    from tqdm.auto import tqdm

    s = run.s
    budget = float(s.time_budget_s or 0.0)
    if budget:
        bar = tqdm(total=budget, initial=min(run.elapsed, budget), desc=desc, unit="s",
                   disable=not progress, dynamic_ncols=True, bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s "
                   "[{elapsed}<{remaining}{postfix}]")
    else:
        bar = tqdm(total=total, initial=run.epoch, desc=desc, unit="ep", disable=not progress, dynamic_ncols=True)
    last_ckpt = time.perf_counter()
    try:
        with sigterm_as_interrupt():
            while run.epoch < total and not (budget and run.elapsed >= budget):
                t0 = time.perf_counter()
                row = step()
                run.epoch += 1
                run.elapsed += time.perf_counter() - t0
                row = {counter: run.epoch, "seconds": round(run.elapsed, 3), **row}
                if s.eval_every and run.epoch % s.eval_every == 0:
                    row["eval_score"] = evaluate()
                run.history.append(row)
                if budget:  # the budget's seconds (training steps only), or the epochs' share of them if ahead
                    done = min(budget, max(run.elapsed, budget * run.epoch / max(total, 1)))
                    bar.update(done - bar.n)
                    bar.set_postfix(ep=f"{run.epoch}/{total}", **postfix(row))
                else:
                    bar.update(1)
                    bar.set_postfix(**postfix(row))
                if time.perf_counter() - last_ckpt >= s.checkpoint_every_s or (
                    s.checkpoint_every and run.epoch % s.checkpoint_every == 0
                ):
                    run.checkpoint()
                    last_ckpt = time.perf_counter()
    except KeyboardInterrupt:
        run.checkpoint()
        raise DistillhubError(
            f"interrupted at {counter.replace('_', '-')} {run.epoch}; checkpoint written to {run.checkpoint_path}: "
            "continue with the same command plus --resume"
        ) from None
    finally:
        bar.close()
    run.checkpoint()
    if progress:
        announce_final(run, counter, total)


def announce_final(run: Run, counter: str, total: int) -> None:
    """One line on stderr before the final evaluation: why training stopped, and what is evaluated now."""
    import sys

    s = run.s
    flag = "--meta-epochs" if counter == "meta_epoch" else "--epochs"
    why = (f"--time-budget-s {s.time_budget_s:g} spent" if s.time_budget_s and run.elapsed >= s.time_budget_s
           else f"{flag} {total} reached")
    n, m = getattr(s, "final_learners", None), getattr(s, "final_episodes", None)
    what = f"{n} learners x {m} episodes (--final-learners, --final-episodes)" if n and m else "the final policy"
    print(f"training stopped after {run.epoch} {counter.replace('_', '-')}s, {run.elapsed:.0f} s ({why}); "
          f"final evaluation: {what}", file=sys.stderr)


def start(run: Run, *, resume: bool) -> None:
    """Load the checkpoint on ``--resume``; refuse to overwrite an existing run otherwise."""
    if resume:
        run.load_state_dict(load_checkpoint(run.checkpoint_path))
    elif run.checkpoint_path.exists():
        raise DistillhubError(f"{run.checkpoint_path} exists: pass --resume to continue that run, or choose another --out")
    torch.set_num_threads(run.s.threads)
    run.out.mkdir(parents=True, exist_ok=True)
    record_session(run, resume=resume)


SESSIONS_FILE = "sessions.json"
"""A run folder's record of every start and resume: the code version, the host and the (meta-)epoch it went on from."""
MAX_SESSIONS_BYTES = 16 << 20
"""Largest ``sessions.json`` read: a few hundred bytes per start or resume, so tens of thousands of them."""


def read_sessions(out: Path) -> list[dict[str, Any]]:
    """The sessions recorded in run folder ``out`` (``[]`` where there is no record). A damaged record (not a
    list, a FIFO, a file larger than :data:`MAX_SESSIONS_BYTES`, nested 20,000 levels deep) reads as none,
    within :mod:`distillhub.safeload`'s bounds: it is only informative, and the training state itself is in
    the checkpoint."""
    from distillhub.safeload import read_json

    path = out / SESSIONS_FILE
    if path_kind(path) == "nothing":
        return []
    try:
        sessions = read_json(path, kind="sessions record", max_bytes=MAX_SESSIONS_BYTES)
    except DistillhubError:
        return []
    return [s for s in sessions if isinstance(s, dict)] if isinstance(sessions, list) else []


def record_session(run: Run, *, resume: bool) -> None:
    """Append this start (or resume) to ``OUT/sessions.json``, so a run that spans machines and code versions
    says which code trained which part of it (``run.json`` lists them)."""
    import datetime
    import json

    path = run.out / SESSIONS_FILE
    if path_kind(path) == "a folder":  # anything else there is replaced below; a folder cannot be, and is no record
        raise DistillhubError(f"{path} is a folder, where the run records its sessions in a file: move it away")
    sessions = read_sessions(run.out)  # a damaged record is started afresh
    sessions.append({"event": "resume" if resume else "start", "epoch": run.epoch, "code_version": code_version(),
                     "hardware": hardware(), "at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")})
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(sessions, indent=1) + "\n")
    tmp.replace(path)


def run_settings(run: Run) -> dict[str, Any]:
    """The run's settings as ``run.json`` and a card record them: the fields its task family ignores left out
    (an Atari run names no ``dims`` or ``env``, a MuJoCo run no ``game``), ``family`` kept."""
    import dataclasses

    skip = set(run.task.impl.settings_skip) - {"family"}
    return {k: v for k, v in dataclasses.asdict(run.s).items() if k not in skip}


def write_run_summary(run: Run, *, algorithm: str, result: dict[str, Any], datapoints: int,
                      extra: dict[str, Any] | None = None, device: str | torch.device | None = None) -> Path:
    """``OUT/run.json``: what Tables 2-4 read from a run (settings, cost, final result, hardware)."""
    import json

    evals = [(r[k], r["eval_score"]) for r in run.history for k in ("meta_epoch", "epoch") if k in r and "eval_score" in r]
    summary = {
        "algorithm": algorithm, "task": run.task.env_id, "epochs": run.epoch, "seconds": round(run.elapsed, 2),
        "seconds_per_epoch": round(run.elapsed / run.epoch, 4) if run.epoch else None,
        "datapoints": datapoints, "result": {k: result[k] for k in result if k in (
            "distribution", "n_learners", "n_episodes", "seed", "mean", "std", "iqm", "ci_low", "ci_high")},
        "periodic_evaluations": [[int(e), float(v)] for e, v in evals],
        "hardware": hardware(device), "code_version": code_version(),
        "sessions": read_sessions(run.out), "settings": run_settings(run),
        **(extra or {}),
    }
    path = run.out / "run.json"
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return path
