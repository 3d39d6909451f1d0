"""Running the real ``distillhub`` CLI from tests, in a subprocess, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args: str, env: dict[str, str] | None = None, check: bool = True) -> subprocess.CompletedProcess:
    """``python -m distillhub ARGS`` from the project root; ``env`` adds to the environment."""
    proc = subprocess.run([sys.executable, "-m", "distillhub", *args], capture_output=True, text=True, timeout=300,
                          check=False, cwd=ROOT, env={**os.environ, **(env or {})})
    if check:
        assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


_FORK_SERVER = r"""
import json, os, resource, signal, sys, traceback
import distillhub.cli as cli
import distillhub.evaluate.tables, distillhub.experiments, distillhub.learners.distributions, distillhub.registry, distillhub.registry.legacy
jobs, out = json.loads(sys.argv[1]), sys.argv[2]
for name, job in jobs.items():
    sys.stdout.flush(); sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        for fd, ext in ((1, "out"), (2, "err")):
            os.dup2(os.open(os.path.join(out, name + "." + ext), os.O_WRONLY | os.O_CREAT | os.O_TRUNC), fd)
{setup}
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:
            traceback.print_exc()
            rc = 1
        sys.stdout.flush(); sys.stderr.flush()
        os._exit(rc or 0)
    _, status = os.waitpid(pid, 0)
    with open(os.path.join(out, name + ".rc"), "w") as f:
        f.write(str(os.waitstatus_to_exitcode(status)))
"""


def fork_server(*setup: str) -> str:
    """Source of a ``python -c`` script that imports the CLI once and runs each job in a forked child.

    Its arguments are a JSON object ``{name: job}`` and a folder; each child writes ``name.out``, ``name.err``
    (its stdout and stderr) and the parent ``name.rc`` (its exit code). ``setup`` are the lines each child
    runs first (``os``, ``resource``, ``signal`` and ``sys`` are imported); they must set ``argv`` from ``job``."""
    return _FORK_SERVER.replace("{setup}", "\n".join(" " * 8 + line for line in setup))
