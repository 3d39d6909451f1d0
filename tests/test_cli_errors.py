"""The real ``distillhub`` CLI on bad inputs: exit code 2, one line on stderr, never a traceback.

Every CLI process pays several seconds of importing torch, pandas and scipy, so the bad inputs run
in a small fork server: one ``python`` process imports ``distillhub.cli`` once, then forks a child
per case that redirects its stdout/stderr to files and runs ``sys.exit(main(argv))`` exactly as
``python -m distillhub`` does (an uncaught exception prints its traceback and exits 1). The pickle
case and ``--help`` also run as genuine ``python -m distillhub`` subprocesses, which covers anything
the fork server could hide (such as a warning printed while the modules are imported). Subcommand
``--help`` runs in-process through the same ``main``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest
import torch

from distillhub.cli import main
from tests.clitools import fork_server

MARKER = "DISTILLHUB-CLI-PAYLOAD-EXECUTED"
FAST = ["--agents", "2", "--episodes", "2", "--no-progress"]


class _Payload:
    def __reduce__(self):
        import builtins

        return (builtins.print, (MARKER,))


def _write_inputs(d):
    g = torch.Generator().manual_seed(0)
    good = {"x": torch.randn(3, 8, generator=g), "y": torch.randn(3, 4, generator=g), "inner_lr": torch.tensor(0.5)}
    torch.save(good, d / "good.pt")
    data = (d / "good.pt").read_bytes()
    (d / "truncated.pt").write_bytes(data[: len(data) // 2])
    (d / "empty.pt").write_bytes(b"")
    torch.save({**good, "x": _Payload()}, d / "evil.pt")
    torch.save({**good, "x": torch.zeros(3, 7)}, d / "shape.pt")
    nan_x = good["x"].clone()
    nan_x[1, 1] = float("nan")
    torch.save({**good, "x": nan_x}, d / "nan.pt")


# name -> (argv, text the error line must contain)
CASES = {
    "missing-file": (["eval", "{d}/absent.pt", *FAST], "no such file"),
    "corrupt-file": (["import", "{d}/truncated.pt", "-o", "{d}/out-corrupt"], "not a readable torch file"),
    "pickle-file": (["eval", "{d}/evil.pt", *FAST], "refusing to load"),
    "pickle-import": (["import", "{d}/evil.pt", "-o", "{d}/out-evil"], "refusing to load"),
    "shape-mismatch": (["import", "{d}/shape.pt", "-o", "{d}/out-shape"], "[3, 7]"),
    "nan": (["eval", "{d}/nan.pt", *FAST], "NaN"),
    "unknown-dist": (["eval", "{d}/good.pt", "--dist", "lamda", *FAST], "did you mean `lambda`"),
    "unknown-dataset": (["eval", "cartpole-2d-k33", *FAST], "unknown dataset"),
    "bad-arch-grid": (["eval", "{d}/good.pt", "--arch-grid", "L=5..0", *FAST], "arch-grid"),
    "empty-file": (["import", "{d}/empty.pt", "-o", "{d}/out-empty"], "empty.pt"),
    "bad-option-value": (["eval", "{d}/good.pt", "--agents", "0", "--no-progress"], "--agents"),
    "precision-not-atari": (["eval", "cartpole-2d-k3", "--precision", "bfloat16", *FAST], "--precision bfloat16 is for Atari"),
    "pipeline-not-atari": (["eval", "cartpole-2d-k3", "--pipeline", "ale-vector", *FAST], "--pipeline ale-vector is for Atari"),
    "precision-arch-grid": (["eval", "cartpole-2d-k3", "--arch-grid", "L=1,h=8", "--precision", "bfloat16", *FAST],
                            "--arch-grid evaluates MLP learners"),
    "bad-precision": (["eval", "cartpole-2d-k3", "--precision", "float16", *FAST], "--precision"),
}
XFAIL: dict[str, str] = {}


FORK_SERVER = fork_server(
    "argv = job",
    'sys.argv = ["distillhub", *argv]',
)
REAL = ("--help", "pickle-file")  # also run as genuine `python -m distillhub` processes


def _env():
    return {k: v for k, v in os.environ.items() if k != "DISTILLHUB_DEBUG"}


def _run(argv, cwd):
    return subprocess.run(
        [sys.executable, "-m", "distillhub", *argv], cwd=cwd, env=_env(), capture_output=True, text=True, timeout=120,
        check=False,
    )


def _fork_server(jobs, cwd):
    out = cwd / "fork-server"
    out.mkdir()
    proc = subprocess.run(
        [sys.executable, "-c", FORK_SERVER, json.dumps(jobs), str(out)],
        cwd=cwd, env=_env(), capture_output=True, text=True, timeout=180, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return {
        name: subprocess.CompletedProcess(
            argv, int((out / f"{name}.rc").read_text()), (out / f"{name}.out").read_text(), (out / f"{name}.err").read_text()
        )
        for name, argv in jobs.items()
    }


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    _write_inputs(d)
    jobs = {name: [a.format(d=d) for a in argv] for name, (argv, _) in CASES.items()}
    jobs["--help"] = ["--help"]
    real_jobs = {f"real:{name}": jobs[name] for name in REAL}
    if not hasattr(os, "fork"):
        real_jobs.update(jobs)
        jobs = {}
    with ThreadPoolExecutor(max_workers=len(real_jobs) + 1) as pool:
        server = pool.submit(_fork_server, jobs, d) if jobs else None
        futures = {name: pool.submit(_run, argv, d) for name, argv in real_jobs.items()}
        results = {name: f.result() for name, f in futures.items()}
        if server is not None:
            results.update(server.result())
    for name in list(results):  # without fork every case ran for real
        results.setdefault(name.removeprefix("real:"), results[name])
    results["_dir"] = d
    return results


@pytest.mark.parametrize(
    "case", [pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=XFAIL[c])) if c in XFAIL else c for c in CASES]
)
def test_bad_input_gives_one_line_and_exit_2(cli_runs, case):
    _check_error(cli_runs[case], *CASES[case])


@pytest.mark.parametrize("case", [c for c in REAL if c in CASES])
def test_bad_input_real_process(cli_runs, case):
    """The same, as a genuine ``python -m distillhub`` process."""
    _check_error(cli_runs[f"real:{case}"], *CASES[case])


def _check_error(proc, argv, needle):
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr[-2000:]
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"distillhub {argv[0]}: error: ")
    assert needle in lines[0]


def test_pickle_payload_never_ran(cli_runs):
    for case in ("pickle-file", "pickle-import", "real:pickle-file"):
        proc = cli_runs[case]
        assert MARKER not in proc.stdout and MARKER not in proc.stderr


def test_failed_import_writes_nothing(cli_runs):
    d = cli_runs["_dir"]
    for out in ("out-corrupt", "out-evil", "out-shape"):
        assert not (d / out).exists()


def test_unknown_dataset_did_you_mean(cli_runs):
    from distillhub.registry import bundled_names

    line = cli_runs["unknown-dataset"].stderr
    assert "`cartpole-2d-k33`" in line
    if "cartpole-2d-k3" in bundled_names():
        assert "did you mean `cartpole-2d-k3`" in line


def test_nan_error_names_the_field(cli_runs):
    assert "`x`" in cli_runs["nan"].stderr


@pytest.mark.parametrize("key", ["--help", "real:--help"])
def test_top_level_help(cli_runs, key):
    proc = cli_runs[key]
    assert proc.returncode == 0 and proc.stderr == ""
    assert "Distilled reinforcement-learning datasets" in proc.stdout
    for cmd in ("eval", "table", "import", "distill", "rl", "list"):
        assert cmd in proc.stdout


SUBCOMMAND_HELP = {
    "eval": "Sample learners from a distribution",
    "table": "Run an experiment definition",
    "import": "into an artifact folder",
    "distill": "Distil a dataset with PPMO",
    "rl": "PPO trained directly on the environment",
    "list": "List the datasets",
}


@pytest.mark.parametrize(
    "cmd",
    [
        c
        for c in sorted(SUBCOMMAND_HELP)
    ],
)
def test_subcommand_help(cmd, capsys):
    """The CLI's own entry point (in-process, to spare a torch import per subcommand)."""
    with pytest.raises(SystemExit) as info:
        main([cmd, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: distillhub {cmd}")
    assert SUBCOMMAND_HELP[cmd] in " ".join(out.split())  # argparse re-wraps the description
