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
                          cwd=ROOT, env={**os.environ, **(env or {})})
    if check:
        assert proc.returncode == 0, proc.stderr[-2000:]
    return proc
