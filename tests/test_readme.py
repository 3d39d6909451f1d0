"""The README's commands are run so the documentation cannot rot."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```bash\n(.*?)```", README, flags=re.S)


def _commands():
    cmds = []
    for block in BLOCKS:
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("distillhub "):
                cmds.append(line)
    return cmds


def test_readme_starts_with_the_two_commands():
    first, second = BLOCKS[0].strip(), BLOCKS[1].strip()
    assert "pip install torch==2.13.0" in first and "distillhub eval" in first
    assert "pip install torch==2.13.0" in second and "pytest" in second
    # the main job's dataset must be bundled
    name = first.split("distillhub eval ")[1].split()[0]
    from distillhub.registry import bundled_names

    assert name in bundled_names()
    ci = (ROOT / ".ci/run").read_text()
    assert 'pip install -q -e ".[test]"' in ci and "pip install -q torch==2.13.0" in ci and "python -m pytest" in ci


FAST = [c for c in _commands() if c.split()[1] in ("list", "eval", "import") and "--agents" in c or c.split()[1] == "list"]
SLOW = [c for c in _commands() if c not in FAST]


def _run(cmd: str, tmp_path: Path) -> None:
    argv = shlex.split(cmd)
    proc = subprocess.run([sys.executable, "-m", "distillhub", *argv[1:]], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{cmd}\n{proc.stderr[-2000:]}"


@pytest.mark.parametrize("cmd", FAST)
def test_readme_fast_commands(cmd, tmp_path):
    _run(cmd, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("cmd", [c for c in SLOW if " distill " not in f" {c} " and " rl " not in f" {c} "])
def test_readme_slow_commands(cmd, tmp_path):
    _run(cmd, tmp_path)


def test_readme_python_api_block():
    block = re.findall(r"```python\n(.*?)```", README, flags=re.S)[0]
    block = block.replace("episodes=20", "episodes=3").replace("n_learners=20, n_episodes=10", "n_learners=3, n_episodes=2")
    exec(compile(block, "README.md", "exec"), {})
