"""The diagnostic scripts under ``scripts/`` that are not run by CI otherwise."""

import runpy
import subprocess
import sys
from pathlib import Path

import torch

from distillhub.dataset import Dataset
from distillhub.families.cartpole import cartpole_task

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "instance_diversity.py"


def _diversity():
    return runpy.run_path(str(SCRIPT))["instance_diversity"]


def test_copies_of_one_instance_are_collinear_and_distinct_ones_are_not():
    """k copies of one state: cosine 1, all energy in one direction; orthogonal states: cosine 0."""
    one = torch.randn(1, 8)
    copies = Dataset.from_tensors(one.repeat(4, 1), torch.randn(4, 4), 0.5, cartpole_task(2), name="t/copies",
                                  provenance={"kind": "test"})
    row = _diversity()(copies)
    assert row["k"] == 4 and row["level"] == 0
    assert abs(row["mean_cosine"] - 1) < 1e-5 and abs(row["top_share"] - 1) < 1e-5
    distinct = Dataset.from_tensors(torch.eye(8)[:4] * 3, torch.zeros(4, 4), 0.5, cartpole_task(2), name="t/distinct",
                                    provenance={"kind": "test"})
    row = _diversity()(distinct)
    assert abs(row["mean_cosine"]) < 1e-6 and abs(row["top_share"] - 0.25) < 1e-5 and row["label_std"] == 0


def test_the_script_prints_a_row_per_dataset_and_refuses_an_unknown_name_in_one_line():
    ok = subprocess.run([sys.executable, str(SCRIPT), "cartpole-2d-k3"], check=False, capture_output=True,
                        text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    assert "| cartpole-2d-k3 | 3 | 0 |" in ok.stdout
    bad = subprocess.run([sys.executable, str(SCRIPT), "no-such-set"], check=False, capture_output=True,
                        text=True, cwd=ROOT)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "no-such-set" in bad.stderr
