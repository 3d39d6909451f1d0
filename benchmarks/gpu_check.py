"""GPU readiness check (issue 13): what one device does for the paper's tables, as one table.

    bash benchmarks/gpu_check.sh [--device cuda|cuda:N|cpu] [--tiny] [--atari DIR]

Rows, each timed on ``--device``:

- a Table 1 cell: ``evaluate`` on ``cartpole-2d-k3``, lambda, 100 learners x 100 episodes;
- Centipede play: agent-steps per second while 16, 64 and 256 learners play (one episode each, capped at
  ``--play-steps``), in float32 and bfloat16 (the evaluator's ``precision``), counted from the second step
  to the last (no initialisation, training, emulator creation or no-op resets);
- init + one-step training seconds per learner, 16 trained together (``kshot_seconds``), on cart-pole and
  on Centipede (the paper's Table 3: 0.18 s per 10-shot training of a learner on an A100);
- seconds per PPMO meta-epoch for cart-pole 2-D, Pong above an encoder of 4 layers and Centipede full
  distillation, at the family's default sizes (the median after the first, warm-up, meta-epoch; the
  paper: 3.73 s per Centipede meta-epoch on an A100);
- a correctness check: the device's cart-pole cell mean lies within 3 standard errors of the CPU's
  (the learners are the same on every device; a CUDA cell draws its episodes from the device's
  generator, so it agrees to noise, not bit for bit).

The Atari dataset is ``rl2sl/centipede-k10`` from the mirror (``DISTILLHUB_MIRROR``, else
``../shared/reference/rl-to-sl-2025`` beside the project), or the dataset folder ``--atari DIR``;
without either the Centipede rows print as skipped. ``--tiny`` runs every row at toy sizes (a few
learners, episodes and steps; 2 meta-epochs), in about a minute on a CPU, so CI keeps this script working.
Exit status 0, or 1 when the correctness check fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

REF = Path(__file__).resolve().parents[2] / "shared/reference/rl-to-sl-2025"
PAPER_KSHOT_S = 0.18  # Table 3, A100: seconds per 10-shot training of a Centipede learner
PAPER_META_EPOCH_S = 3.73  # Table 3, A100: seconds per Centipede meta-epoch


@dataclass(frozen=True)
class Sizes:
    cell: tuple[int, int]  # learners x episodes of the Table 1 cell
    play_learners: tuple[int, ...]
    play_steps: int
    meta_epochs: int
    ppmo_small: bool  # toy rollouts instead of the family's defaults


FULL = Sizes(cell=(100, 100), play_learners=(16, 64, 256), play_steps=100, meta_epochs=4, ppmo_small=False)
TINY = Sizes(cell=(8, 4), play_learners=(2, 4, 8), play_steps=12, meta_epochs=2, ppmo_small=True)


class Budget:
    """Wall seconds left to the check: a row that would start after them is skipped with a line."""

    def __init__(self, seconds: float) -> None:
        self.seconds, self.start = seconds, time.perf_counter()

    def spent(self, table: Table, what: str) -> bool:
        used = time.perf_counter() - self.start
        if self.seconds and used > self.seconds:
            table.add(what, "skipped", note=f"--budget-s {self.seconds:g} spent ({used:.0f} s)")
            return True
        return False


class Table:
    """Rows of ``what | value | unit | paper (A100) | note``, printed as they come and again at the end."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str, str]] = []

    def add(self, what: str, value: float | str | None, unit: str = "", paper: str = "", note: str = "") -> None:
        text = value if isinstance(value, str) else "-" if value is None else f"{value:.4g}"
        self.rows.append((what, text, unit, paper, note))
        print(f"  {what}: {text} {unit}{f'  ({note})' if note else ''}", file=sys.stderr, flush=True)

    def render(self) -> str:
        head = ("what", "value", "unit", "paper (A100)", "note")
        widths = [max(len(r[i]) for r in [head, *self.rows]) for i in range(len(head))]
        lines = [" | ".join(c.ljust(w) for c, w in zip(head, widths)).rstrip(),
                 "-+-".join("-" * w for w in widths)]
        lines += [" | ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in self.rows]
        return "\n".join(lines)


def sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def mean_se(scores: np.ndarray) -> tuple[float, float]:
    a = np.asarray(scores, dtype=np.float64)
    a = a[~np.isnan(a)]
    se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else float("nan")
    return float(a.mean()) if a.size else float("nan"), se


def cartpole_cell(table: Table, dev: torch.device, sizes: Sizes) -> bool:
    """The Table 1 cell on ``dev`` and, as the reference, on the CPU; True if they agree to noise."""
    from distillhub.api import load
    from distillhub.evaluate.core import evaluate

    ds = load("cartpole-2d-k3")
    n, m = sizes.cell
    res = evaluate(ds, "lambda", n_learners=n, n_episodes=m, seed=0, device=dev)
    mean, se = mean_se(res.scores)
    table.add(f"Table 1 cell: cartpole-2d-k3 lambda {n}x{m}", res.seconds, "s", note=f"mean {mean:.1f} ± {se:.1f} SE")
    if dev.type == "cpu":
        table.add("check: device cell vs CPU cell", "ok", note="the device is the CPU: its cell is the reference")
        return True
    ref = evaluate(ds, "lambda", n_learners=n, n_episodes=m, seed=0, device="cpu")
    ref_mean, ref_se = mean_se(ref.scores)
    both = math.hypot(se, ref_se)
    gap = abs(mean - ref_mean)
    ok = gap <= 3 * both or gap <= 1e-6 * max(1.0, abs(ref_mean))  # every learner at the cap: SE 0, means equal
    table.add("check: device cell vs CPU cell", "ok" if ok else "FAILED",
              note=f"CPU {ref_mean:.1f} ± {ref_se:.1f} SE in {ref.seconds:.1f} s; gap {gap:.2f}"
                   + (f" = {gap / both:.2f} combined SE (limit 3)" if both else ""))
    return ok


def atari_dataset(folder: str | None):
    """The Atari dataset to play and train on, and where it came from (None: none available)."""
    from distillhub.registry import load_dataset

    if folder:
        return load_dataset(folder), folder
    mirror = os.environ.get("DISTILLHUB_MIRROR") or (str(REF) if REF.is_dir() else None)
    if not mirror or not Path(mirror).is_dir():
        return None, "no mirror (DISTILLHUB_MIRROR) and no --atari DIR"
    return load_dataset("rl2sl/centipede-k10", mirror=mirror), "rl2sl/centipede-k10"


def atari_play(table: Table, dev: torch.device, sizes: Sizes, ds, pipeline: str, budget: Budget) -> None:
    """The evaluator's play on ``dev``, smallest batches first (a spent budget skips the largest)."""
    from distillhub.evaluate.core import evaluate

    for n in sizes.play_learners:
        for precision in ("float32", "bfloat16"):
            what = f"{ds.name} play: {n} learners, {precision}"
            if budget.spent(table, what):
                continue
            marks: list[tuple[float, int]] = []  # (time after step t, slots still running)
            res = evaluate(ds, "lambda", n_learners=n, n_episodes=1, seed=0, device=dev, precision=precision,
                           max_steps=sizes.play_steps, pipeline=pipeline or None,
                           on_step=lambda t, running, marks=marks: marks.append((time.perf_counter(), running)))
            steps = sum(r for _, r in marks[:-1])  # steps 2..T: each is taken by the slots running after the one before
            seconds = marks[-1][0] - marks[0][0] if len(marks) > 1 else float("nan")
            rate = steps / seconds if seconds and seconds > 0 else None
            table.add(what, rate, "agent-steps/s", note=f"{steps} steps in {seconds:.2f} s (cell {res.seconds:.1f} s)")


def kshot(table: Table, dev: torch.device, ds, label: str, paper: str = "") -> None:
    from distillhub.evaluate.cost import kshot_seconds

    kshot_seconds(ds, "lambda", n=2, repeats=1, device=dev)  # warm-up (CUDA context, kernels)
    table.add(f"init + one-step training per learner: {label} (16 together)",
              kshot_seconds(ds, "lambda", device=dev), "s", paper=paper)


def meta_epochs(table: Table, dev: torch.device, sizes: Sizes, label: str, budget: Budget, paper: str = "",
                **overrides) -> None:
    """A few PPMO meta-epochs on ``dev`` at the family's defaults (toy rollouts with ``--tiny``)."""
    from distillhub.distill.ppmo import PPMORun
    from distillhub.distill.settings import PPMOSettings, family_defaults

    what = f"PPMO meta-epoch: {label}"
    if budget.spent(table, what):
        return

    family = overrides["family"]
    values = {**family_defaults(PPMOSettings, family), **overrides, "device": str(dev), "eval_every": 0}
    if sizes.ppmo_small:
        values.update(n_envs=2, n_steps=16, minibatch=16)
    with tempfile.TemporaryDirectory() as tmp:
        run = PPMORun(PPMOSettings(**values), Path(tmp) / "run")
        try:
            seconds, row = [], {}
            for _ in range(sizes.meta_epochs):
                t0 = time.perf_counter()
                row = run.meta_epoch()
                sync(dev)
                seconds.append(time.perf_counter() - t0)
        finally:
            run.env.close()
    timed = seconds[1:] or seconds
    phases = ", ".join(f"{k[2:]} {row[k]:.2f}" for k in ("t_rollout", "t_meta_forward", "t_meta_backward", "t_critic")
                       if k in row)
    table.add(what, statistics.median(timed), "s", paper=paper,
              note=f"median of {len(timed)} after a {seconds[0]:.2f} s warm-up; {run.s.n_envs} envs x {run.s.n_steps} "
                   f"steps, minibatch {run.s.minibatch}, {run.s.precision}; last: {phases} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], epilog="\n".join(__doc__.splitlines()[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda", help="cuda, cuda:N or cpu (default: cuda)")
    ap.add_argument("--tiny", action="store_true", help="toy sizes: a minute on a CPU (for CI)")
    ap.add_argument("--atari", metavar="DIR",
                    help="an Atari dataset folder (default: rl2sl/centipede-k10 from the mirror)")
    ap.add_argument("--pipeline", default="", help="the Atari play's pipeline (default: the card's; e.g. ale-vector)")
    ap.add_argument("--play-steps", type=int, default=0, help="agent steps per learner in the Centipede play")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: 1, as the runs)")
    ap.add_argument("--budget-s", type=float, default=None,
                    help="skip the rows that would start after this many seconds (default: 420, 0 with --tiny: none)")
    args = ap.parse_args(argv)

    from distillhub.errors import DistillhubError
    from distillhub.limits import check_device

    try:
        dev = check_device(args.device)
    except DistillhubError as exc:
        print(f"gpu_check: error: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    sizes = TINY if args.tiny else FULL
    if args.play_steps:
        sizes = dataclasses.replace(sizes, play_steps=args.play_steps)
    budget = Budget(args.budget_s if args.budget_s is not None else 0.0 if args.tiny else 420.0)
    where = torch.cuda.get_device_name(dev) if dev.type == "cuda" else (platform.processor() or platform.machine())
    print(f"gpu_check on {dev} ({where}); {os.cpu_count()} CPU cores, torch {torch.__version__} "
          f"({torch.get_num_threads()} threads){'; --tiny sizes' if args.tiny else ''}", flush=True)
    table = Table()
    ok = cartpole_cell(table, dev, sizes)
    from distillhub.api import load

    kshot(table, dev, load("cartpole-2d-k3"), "cartpole-2d-k3")
    ds, source = atari_dataset(args.atari)
    if ds is not None:
        kshot(table, dev, ds, ds.name, paper=f"{PAPER_KSHOT_S} s per 10-shot training")
    meta_epochs(table, dev, sizes, "cartpole 2-D", budget, family="cartpole", dims=2)
    meta_epochs(table, dev, sizes, "Pong, encoder level 4", budget, family="atari", game="Pong", encoder_level=4)
    meta_epochs(table, dev, sizes, "Centipede, full distillation (k = 10)", budget, paper=f"{PAPER_META_EPOCH_S} s",
                family="atari", game="Centipede", k=10, encoder_level=0)
    if ds is None:
        table.add("Centipede play", "skipped", note=source)
    else:
        atari_play(table, dev, sizes, ds, args.pipeline, budget)
    print(table.render())
    print(f"total {time.perf_counter() - budget.start:.1f} s; correctness check {'passed' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
