"""The CLI's main paths, run as a user would run them."""

import json
import subprocess
import sys
from pathlib import Path

from distillhub.dataset import Dataset

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, cwd=ROOT):
    proc = subprocess.run([sys.executable, "-m", "distillhub", *args], capture_output=True, text=True, timeout=600,
                          cwd=cwd, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_import_then_eval_folder_json(tmp_path, reference_dir):
    out = tmp_path / "cp2d"
    proc = _cli("import", str(reference_dir / "ND_cartpole/distiller_sd_2dcp_b3.pt"), "-o", str(out))
    assert "k = 3" in proc.stdout
    ds = Dataset.load(out)
    assert ds.card.meta["provenance"]["source_sha256"].startswith("b00fb171")
    assert ds.card.meta["provenance"]["source_url"].endswith("ND_cartpole/distiller_sd_2dcp_b3.pt")
    rows = json.loads(_cli("eval", str(out), "--dist", "lambda,xe", "--agents", "4", "--episodes", "3",
                           "--format", "json", "--no-progress").stdout)
    assert [r["distribution"] for r in rows] == ["lambda", "xe"]
    assert all(r["n_learners"] == 4 and r["n_episodes"] == 3 for r in rows)


def test_eval_bundled_by_name_and_namespace_with_output(tmp_path):
    out = tmp_path / "t.csv"
    _cli("eval", "distillhub/cartpole-2d-k3", "--agents", "3", "--episodes", "2", "--format", "csv", "--output", str(out),
         "--no-progress", "--random-agent")
    lines = out.read_text().splitlines()
    assert lines[0].startswith("dataset,distribution,n_learners,n_episodes,seed,mean,std,iqm,ci_low,ci_high,seconds")
    assert len(lines) == 3 and "random-agent" in lines[2]


def test_arch_grid_cli_markdown():
    proc = _cli("eval", "cartpole-2d-k3", "--arch-grid", "L=0..1,h=32..64", "--agents", "2", "--episodes", "2",
                "--format", "md", "--no-progress")
    assert "h=32" in proc.stdout and "h=64" in proc.stdout and "L=1" in proc.stdout


def test_table_command_writes_results(tmp_path):
    _cli("table", "eval/random_agent.yaml", "--agents", "3", "--episodes", "2", "--results-dir", str(tmp_path),
         "--no-progress")
    md = (tmp_path / "random_agent.md").read_text()
    assert "cartpole-5d" in md and "3 learners x 2 episodes" in md
    assert len(json.loads((tmp_path / "random_agent.json").read_text())) == 5


def test_nas_example_prints_a_ranking():
    proc = subprocess.run([sys.executable, "examples/nas_random_search.py", "--candidates", "4", "--episodes", "3"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stdout.splitlines()[2:] if line.strip()[:1].isdigit()]
    assert len(lines) == 4
    means = [float(line.split()[-3]) for line in lines]
    assert means == sorted(means, reverse=True)


def test_a_reader_that_leaves_the_pipe_early_is_no_error():
    """`distillhub show NAME | head -2`: once head has its lines the rest of the output has nowhere to go."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "distillhub", "show", "distillhub/cartpole-2d-k3"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the child has written anything: every write of its output fails
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and err == "", err
