"""The README's commands are run so the documentation cannot rot.

Each bash block runs in order, in a fresh folder, with one cache and no network: a command that
would download (a ``curl`` of an upstream URL, ``pull``/``eval`` of a registered name that is not
bundled) runs exactly as written with ``DISTILLHUB_MIRROR`` pointing at the authors' files, which
is how the same command works offline; without a mirror the block runs up to that command and
skips, saying how to enable the rest.
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
import urllib.parse
from pathlib import Path

import pytest

try:
    from conftest import NEEDS_MIRROR, authors_mirror
except ImportError:  # run from the project root as a package
    from tests.conftest import NEEDS_MIRROR, authors_mirror

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```bash\n(.*?)```", README, flags=re.DOTALL)
LONG = ("table", "distill", "rl", "fidelity", "nasbench")  # minutes-long jobs, or (nasbench) a study's cached runs: tested
# through the same CLI with tiny budgets elsewhere
DOWNLOADERS = ("curl ", "wget ")


def _steps(block: str) -> list[str]:
    """The block's commands (``distillhub ...`` and downloads), comments stripped, ``&&`` split."""
    steps = []
    for line in block.splitlines():
        line = line.split("  #")[0].strip()
        for part in line.split("&&"):
            part = part.strip()
            if part.startswith("distillhub ") or part.startswith(DOWNLOADERS):
                steps.append(part)
    return steps


def _commands(block: str) -> list[str]:
    return [s for s in _steps(block) if s.startswith("distillhub ")]


def _upstream_urls() -> set[str]:
    from distillhub.registry.index import load_index

    return {f["url"] for e in load_index().values() for f in e.source.get("files") or []}


def _needs_network(step: str) -> bool:
    """Would this command reach a server on a machine with an empty cache?"""
    if step.startswith(DOWNLOADERS):
        return True
    from distillhub.cli import build_parser
    from distillhub.errors import DatasetNotFoundError
    from distillhub.registry.index import parse_ref, resolve

    args = build_parser().parse_args(shlex.split(step)[1:])
    names = {"pull": getattr(args, "names", []), "eval": getattr(args, "datasets", [])}.get(args.command, [])
    for name in names:
        if name.startswith("hf://"):
            return True
        try:
            entry = resolve(parse_ref(name)[0])
        except DatasetNotFoundError:
            continue  # a folder or file made by an earlier step
        if entry.source["kind"] != "bundled":
            return True
    return False


def _download(step: str, cwd: Path, mirror: Path) -> None:
    """``curl -fLO URL`` / ``curl -o FILE URL``, served from the mirror: the URL must be an upstream URL
    of the index, and the mirror must hold it where the README says a mirror keeps it."""
    from distillhub.registry.sources import mirror_path

    argv = shlex.split(step)
    url = next(a for a in argv if a.startswith("https://"))
    assert url in _upstream_urls(), f"{step}: not an upstream URL listed in cards/"
    local = mirror_path(url, mirror)
    assert local is not None, f"{step}: the mirror {mirror} holds no copy of {url}"
    name = argv[argv.index("-o") + 1] if "-o" in argv else Path(urllib.parse.urlparse(url).path).name
    shutil.copy(local, cwd / name)


def _check_output(step: str, out: str, cwd: Path) -> None:
    """Something in the output says the command did what the README says it does."""
    from distillhub.cli import build_parser

    args = build_parser().parse_args(shlex.split(step)[1:])
    if args.command == "pull":
        for name in args.names:
            assert f"{name}: " in out and "sha256" in out, out
    elif args.command == "eval":
        dists = args.dist.split(",") if not args.arch_grid else []
        assert all(d in out for d in dists) and ("mean" in out or "h=" in out), out
    elif args.command == "import":
        assert out.startswith("imported ") and (cwd / args.out / "dataset.safetensors").is_file(), out
    elif args.command == "show":
        assert args.name.split("/")[-1] in out and "sha256" in out, out
    elif args.command == "search":
        assert args.text in out, out
    elif args.command == "list":
        assert out.strip() and "no dataset matches" not in out, out
    elif args.command == "verify":
        assert ": ok" in out and "MISMATCH" not in out, out
    elif args.command == "rm":
        assert out.startswith("removed "), out


def _run(cmd: str, *, cwd: Path = ROOT, mirror: Path | None = None) -> subprocess.CompletedProcess:
    argv = shlex.split(cmd)
    env = {**os.environ, "DISTILLHUB_OFFLINE": "1", "HF_HUB_OFFLINE": "1"}  # never the network, in a test
    env.pop("DISTILLHUB_MIRROR", None)
    if mirror is not None:
        env["DISTILLHUB_MIRROR"] = str(mirror)
    extra = ["--no-progress"] if argv[1] in ("eval", "pull", "table") else []
    proc = subprocess.run([sys.executable, "-m", "distillhub", *argv[1:], *extra],
                          check=False, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{cmd}\n{proc.stderr[-2000:]}"
    return proc


def test_readme_starts_with_the_two_commands():
    first, second = BLOCKS[0].strip(), BLOCKS[1].strip()
    assert "pip install torch==2.13.0" in first and "distillhub eval" in first
    assert "pip install torch==2.13.0" in second and "pytest" in second
    name = first.split("distillhub eval ")[1].split()[0]
    from distillhub.registry import bundled_names

    assert name in bundled_names(), "the main job must run on a dataset bundled with the package"
    ci = (ROOT / ".ci/run").read_text()
    assert "pip install -q torch==2.13.0" in ci and 'pip install -q -e ".[test]"' in ci and "python -m pytest" in ci


def test_readme_commands_run_as_written_in_a_users_clone():
    """No command leans on a folder beside our checkout or on a mirror: a user with a network runs them as shown."""
    for step in (s for b in BLOCKS for s in _steps(b)):
        assert "../" not in step and "--mirror" not in step and "shared/reference" not in step, step
    assert "../shared" not in README


BLOCK_IDS = [i for i, b in enumerate(BLOCKS) if i != 1 and _commands(b)]


@pytest.mark.parametrize("i", BLOCK_IDS, ids=lambda i: f"block{i}")
def test_readme_block_runs_in_order(i, tmp_path):
    """Each bash block's commands, in order, in a fresh folder with one cache (so `pull` then `eval` works as shown)."""
    steps = [s for s in _steps(BLOCKS[i]) if s.startswith(DOWNLOADERS) or s.split()[1] not in LONG]
    if not steps:
        pytest.skip("only long jobs in this block (their flags are checked by test_readme_long_commands_parse)")
    mirror = authors_mirror()
    for step in steps:
        if _needs_network(step) and mirror is None:
            pytest.skip(f"{NEEDS_MIRROR}; `{step}` downloads")
        if step.startswith(DOWNLOADERS):
            _download(step, tmp_path, mirror)
            continue
        proc = _run(step, cwd=tmp_path, mirror=mirror)
        _check_output(step, proc.stdout, tmp_path)


FAKE_CURL = r'''#!/usr/bin/env python3
"""curl -fsSL --create-dirs -o OUT URL, served from the folder $FAKE_CURL_FROM (a mirror: host/path or a trailing part)."""
import os, shutil, sys, urllib.parse
from pathlib import Path
argv = sys.argv[1:]
out, url = Path(argv[argv.index("-o") + 1]), next(a for a in argv if a.startswith("https://"))
u = urllib.parse.urlparse(url)
parts = [p for p in urllib.parse.unquote(u.path).split("/") if p]
root = Path(os.environ["FAKE_CURL_FROM"])
found = next((c for c in [root / u.netloc / Path(*parts)] + [root / Path(*parts[i:]) for i in range(len(parts))]
              if c.is_file()), None)
if found is None:
    sys.exit(f"curl: (22) The requested URL returned error: 404 ({url})")
out.parent.mkdir(parents=True, exist_ok=True)
shutil.copy(found, out)
'''


def test_readme_mirror_recipe_builds_a_mirror_pull_accepts(tmp_path, reference_dir):
    """The 'Air-gapped mirror' recipe, run by bash with a curl that answers from the authors' files:
    it fetches every upstream URL of cards/rl2sl into `mirror/<host>/<path>`, and pull takes them there."""
    block = next(b for b in BLOCKS if "--create-dirs" in b)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "curl").write_text(FAKE_CURL)
    (bin_dir / "curl").chmod(0o755)
    work = tmp_path / "clone"
    work.mkdir()
    (work / "cards").symlink_to(ROOT / "cards")
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ['PATH']}", "FAKE_CURL_FROM": str(reference_dir)}
    proc = subprocess.run(["bash", "-euo", "pipefail", "-c", block], check=False, cwd=work, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    mirror = work / "mirror"
    rl2sl = {f["url"] for e in _index_values("rl2sl/") for f in e.source["files"]}
    got = {"https://" + p.relative_to(mirror).as_posix() for p in mirror.rglob("*") if p.is_file()}
    assert got == rl2sl
    from distillhub.registry.ops import pull

    assert pull("centipede-k10", mirror=mirror, progress=False).k == 10


def _index_values(prefix: str):
    from distillhub.registry.index import load_index

    return [e for n, e in load_index().items() if n.startswith(prefix)]


@pytest.mark.slow
@pytest.mark.parametrize("cmd", [c for b in BLOCKS for c in _commands(b) if c.split()[1] == "table"])
def test_readme_table_commands(cmd, tmp_path):
    from distillhub.experiments import load_experiment

    exp = load_experiment(ROOT / shlex.split(cmd)[2])
    proc = _run(f"{cmd} --results-dir {tmp_path}", mirror=authors_mirror())
    assert proc.stdout.startswith(exp.title + "\n"), proc.stdout[:500]
    md = (tmp_path / f"{exp.name}.md").read_text()
    assert md.startswith(f"# {exp.title}\n") and "|" in md
    assert f"wrote {tmp_path / exp.name}.md, .csv and .json" in proc.stderr


def test_readme_python_api_block(capsys):
    """The README's Python block runs, and what it prints is what its comments say: the trained module's
    score (one row, a mean over its episodes) and the evaluator's rows, one per distribution."""
    import pandas as pd

    block = re.findall(r"```python\n(.*?)```", README, flags=re.DOTALL)[0]
    block = block.replace("episodes=20", "episodes=3").replace("n_learners=20, n_episodes=10", "n_learners=3, n_episodes=2")
    printed = []

    def record(*args, **kwargs):
        printed.extend(args)
        print(*args, **kwargs)

    exec(compile(block, "README.md", "exec"), {"print": record})  # noqa: S102 - the README's own code, as a reader runs it
    out = capsys.readouterr().out
    assert len(printed) == 2 and all(isinstance(p, pd.DataFrame) for p in printed), printed
    score, table = printed
    assert list(score["model"]) == ["model-0"] and list(score["episodes"]) == [3]
    assert 1 <= score["mean"].iloc[0] <= 500 and {"std", "iqm"} <= set(score.columns)
    assert list(table["distribution"]) == ["lambda", "random-h"] and set(table["dataset"]) == {"cartpole-2d-k3"}
    assert list(table["n_learners"]) == [3, 3] and list(table["n_episodes"]) == [2, 2]
    assert table["mean"].between(1, 500).all() and (table["ci_low"] <= table["ci_high"]).all()
    assert "model-0" in out and "random-h" in out and "cartpole-2d-k3" in out


@pytest.mark.parametrize("cmd", [c for b in BLOCKS for c in _commands(b) if c.split()[1] in LONG], ids=lambda c: c[:60])
def test_readme_long_commands_parse(cmd):
    """The long jobs are not run here, but their flags must exist and their values parse."""
    from distillhub.cli import build_parser

    args = build_parser().parse_args(shlex.split(cmd)[1:])
    assert args.command == cmd.split()[1]
