"""The ``distillhub`` command line: a thin layer over the Python API."""

from __future__ import annotations

import argparse
import os
import sys

# torch reads OMP_NUM_THREADS once, when it is first imported, and some kernels keep that first count's
# blocking even after torch.set_num_threads. Every hot path runs on one thread (evaluation chunks,
# training at --threads 1), and Ray starts its workers with OMP_NUM_THREADS=1: starting torch here the
# same way makes a run in this process compute, bit for bit, what it computes as a Ray task. A value
# the user set is kept.
os.environ.setdefault("OMP_NUM_THREADS", "1")

from distillhub.commands import curves, evaluate, fidelity, legacy, nasbench, registry, site, training
from distillhub.commands.base import Command, Parser
from distillhub.constants import DEBUG, env
from distillhub.errors import DistillhubError, one_line

EPILOG = """examples:
  distillhub eval cartpole-2d-k3 --dist lambda,xe,random-h
  distillhub eval cartpole-2d-k3 --arch-grid L=0..5,h=32..256 --agents 20 --episodes 10
  distillhub import distiller_sd_2dcp_b3.pt -o datasets/rl2sl-cartpole-2d-k3
  distillhub table eval/table1.yaml
  distillhub distill cartpole --dims 2 --k 3 --time-budget-s 1500 -o runs/cp2d
  distillhub distill atari --game pong --k 4 --encoder-level 4
  distillhub distill mujoco --env Reacher-v4 --k 64 --time-budget-s 2700
  distillhub rl cartpole --dims 2
  distillhub rl mujoco --env Reacher-v4
  distillhub fidelity cartpole-2d-k3 --space mlp --n-archs 200 --ppo-steps 100000 --seeds 3 --jobs 2
  distillhub nasbench build eval/fidelity_gt.yaml -o runs/nasbench-gt && distillhub nasbench replay runs/nasbench-gt
  distillhub table eval/table1.yaml --executor ray --ray-address auto
  distillhub distill cartpole --dims 2 --k 3 --seeds 0..4 --executor ray
  distillhub site -o site && distillhub site --serve

Every command that writes takes -o/--output (a file, or a run folder for distill, rl, fidelity,
import and site; --out and -O are the old spellings). Set DISTILLHUB_DEBUG=1 to see full tracebacks."""


# in the order `distillhub --help` lists them
COMMANDS: dict[str, Command] = {c.name: c for c in (
    evaluate.EVAL, evaluate.TABLE, legacy.IMPORT, training.DISTILL, training.RL, registry.LIST, registry.SEARCH,
    registry.SHOW, curves.CURVES, registry.PULL, registry.VERIFY, registry.RM, fidelity.FIDELITY, nasbench.NASBENCH,
    registry.PUSH, site.SITE,
)}


def build_parser() -> argparse.ArgumentParser:
    """The ``distillhub`` parser; each command's arguments are added when that command is parsed."""
    from distillhub.constants import version

    p = Parser(prog="distillhub",
               description="Distilled reinforcement-learning datasets: evaluate, distil, import and tabulate.",
               epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"distillhub {version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS.values():
        command.add_to(sub)
    return p


def _os_error(exc: OSError) -> str:
    """One line for an error the operating system raised: what it said, about which path, and where
    distillhub's own paths come from."""
    what = exc.strerror or (str(exc).splitlines() or [exc.__class__.__name__])[0]
    paths = " -> ".join(str(p) for p in (exc.filename, exc.filename2) if p is not None)
    hint = " (the dataset cache is DISTILLHUB_CACHE; outputs go where -o/--output says)"
    return f"{paths}: {what}{hint}" if paths else f"{what}{hint}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from distillhub.limits import memory_limit_of

    try:
        with memory_limit_of(getattr(args, "memory_limit", None)):
            rc = COMMANDS[args.command].run(args)
        sys.stdout.flush()  # a reader that left shows up here, as a BrokenPipeError
        return rc
    except DistillhubError as exc:
        if env(DEBUG):
            raise
        print(f"distillhub {args.command}: error: {one_line(str(exc))}", file=sys.stderr)  # one bounded line
        return 2
    except BrokenPipeError:  # `distillhub show NAME | head`: the reader left, which is no error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the interpreter's final flush does not complain
        return 0
    except OSError as exc:  # the machine refused (a read-only or full disk, a file where a folder should be)
        if env(DEBUG):
            raise
        print(f"distillhub {args.command}: error: {one_line(_os_error(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"distillhub {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
