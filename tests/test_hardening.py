"""Issue 16, "nothing lost, nothing exhausted, no traceback": items 2, 7, 8, 9, 10 and part of 11.

Tables of bad inputs, each of which must give one ``DistillhubError`` line (on the CLI: exit code 2,
one line on stderr, no traceback), never a raw exception, never an allocation that grows until the
process is killed, never a score for learners that cannot act.

The CLI cases run in a small fork server (as in ``test_cli_errors.py``): one process imports
``distillhub.cli`` once and forks a child per case. Each child runs under an address-space limit
(``RLIMIT_AS``, 8 GiB) and an alarm, so a case that tries to allocate 64 GB or to sample 10^8 learners
fails as a traceback (a regression) instead of exhausting the machine running the tests.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import distillhub as dh
from distillhub.card import parse_card, render_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset
from distillhub.errors import (
    DistillhubError,
    InvalidArgumentError,
    InvalidDatasetError,
    InvalidModelError,
    InvalidSpecError,
    MemoryLimitError,
    UnknownNameError,
)
from distillhub.evaluate.core import evaluate, score_policies
from distillhub.evaluate.stats import summarize
from distillhub.families.atari import atari_task
from distillhub.families.cartpole import cartpole_task
from distillhub.learners.distributions import Distribution, parse_arch_grid
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import check_memory, memory_limit, memory_limit_of, parse_size
from distillhub.registry.legacy import import_legacy
from tests.clitools import fork_server

FAST = ["--agents", "2", "--episodes", "2", "--no-progress"]
BUNDLED = Path(dh.__file__).parent / "data" / "cartpole-2d-k3"
LONG = "a" * 300


# ------------------------------------------------------------------------------------------ inputs
def _good(g=None):
    g = g or torch.Generator().manual_seed(0)
    return {"x": torch.randn(3, 8, generator=g), "y": torch.randn(3, 4, generator=g), "inner_lr": torch.tensor(0.5)}


def _legacy_files(d: Path) -> None:
    good = _good()
    torch.save(good, d / "good.pt")
    # item 2: 2 KB files whose stride-0 (expanded) tensors stand for 64 GB, or for k = 1,000,000
    torch.save({"x": torch.zeros(1, 1).expand(1_000_000, 16_000), "y": torch.zeros(1, 1).expand(1_000_000, 8_000),
                "inner_lr": torch.tensor(0.5)}, d / "huge.pt")
    torch.save({"x": torch.zeros(1, 1).expand(1_000_000, 8), "y": torch.zeros(1, 1).expand(1_000_000, 4),
                "inner_lr": torch.tensor(0.5)}, d / "bigk.pt")
    torch.save({**good, "x": torch.zeros(1, 1).expand(3, 1_000_000_000)}, d / "wide.pt")
    # item 8: what `.float().reshape(())` and `.contiguous()` choke on
    torch.save({**good, "inner_lr": torch.tensor([0.5, 0.2])}, d / "lr-vector.pt")
    torch.save({**good, "x": torch.empty(3, 8, device="meta")}, d / "meta.pt")
    torch.save({**good, "x": good["x"].to_sparse()}, d / "sparse.pt")
    with warnings.catch_warnings():  # torch deprecates quantized tensors, which is why a file may still hold one
        warnings.simplefilter("ignore")
        torch.save({**good, "x": torch.quantize_per_tensor(good["x"], 0.1, 0, torch.qint8)}, d / "quantized.pt")
    # item 11: a complex x would be imported with its imaginary part dropped
    torch.save({**good, "x": good["x"].to(torch.complex64) * (1 + 1j)}, d / "complex.pt")
    torch.save({**good, "x": good["x"][:, :1].squeeze(1)}, d / "x-vector.pt")


def _card_folder(d: Path, name: str, edit=None, tensors=None) -> Path:
    """A copy of the bundled cartpole-2d-k3 with its card's front matter edited by ``edit(meta)``
    (and its tensors replaced by ``tensors``), the card's sha256 kept true to the tensors."""
    import hashlib

    from safetensors.torch import save_file

    folder = d / name
    folder.mkdir()
    t = load_file(str(BUNDLED / TENSORS_FILE))
    save_file({**t, **(tensors or {})}, str(folder / TENSORS_FILE))
    card = parse_card((BUNDLED / CARD_FILE).read_text(), validate=False)
    card.meta["sha256"] = hashlib.sha256((folder / TENSORS_FILE).read_bytes()).hexdigest()
    if edit is not None:
        edit(card.meta)
    (folder / CARD_FILE).write_text(render_card(card))
    return folder


def _set(path: str, value):
    def edit(meta):
        node = meta
        *parents, last = path.split(".")
        for p in parents:
            node = node[p]
        node[last] = value

    return edit


def _atari_folder(d: Path, name: str, conv0_shape=(32, 4, 8, 8)) -> Path:
    """A Centipede dataset of encoder level 1 whose conv0 weight has ``conv0_shape``."""
    import hashlib

    from safetensors.torch import save_file

    g = torch.Generator().manual_seed(0)
    enc = {"encoder.conv0.weight": torch.randn(32, 4, 8, 8, generator=g) * 0.01, "encoder.conv0.bias": torch.zeros(32)}
    ds = Dataset.from_tensors(torch.rand(10, 4, 84, 84, generator=g), torch.randn(10, 18, generator=g), 0.1,
                              atari_task("Centipede"), name="test/centipede-l1", provenance={"kind": "test"}, extras=enc)
    folder = ds.save(d / name)
    t = load_file(str(folder / TENSORS_FILE))
    t["encoder.conv0.weight"] = torch.zeros(conv0_shape)
    save_file(t, str(folder / TENSORS_FILE))
    card = parse_card((folder / CARD_FILE).read_text(), validate=False)
    card.meta["sha256"] = hashlib.sha256((folder / TENSORS_FILE).read_bytes()).hexdigest()
    (folder / CARD_FILE).write_text(render_card(card))
    return folder


CARD_EDITS = {  # item 8: card fields of the wrong type; item 11: card contradictions
    "action-space-list": (_set("task.action_space", [4]), "task.action_space"),
    "action-space-string": (_set("task.action_space", "discrete"), "task.action_space"),
    "action-space-n-string": (_set("task.action_space.n", "four"), "task.action_space.n"),
    "env-kwargs-list": (_set("task.env_kwargs", [2]), "task.env_kwargs"),
    "dims-bool": (_set("task.env_kwargs.dims", True), "task.env_kwargs.dims"),
    "observation-shape-int": (_set("task.observation_shape", 8), "task.observation_shape"),
    "observation-shape-strings": (_set("task.observation_shape", ["8"]), "task.observation_shape"),
    "task-name-dims": (_set("task.name", "cartpole-3d"), "task.name"),
    "k-min-negative": (_set("k_min", -2), "k_min"),
    "k-min-wrong": (_set("k_min", 5), "k_min"),
    "k-huge": (_set("k", 10**9), "k"),
    "steps-5": (_set("inner_optimizer.steps", 5), "inner_optimizer.steps"),
    "adam": (_set("inner_optimizer.name", "adam"), "inner_optimizer.name"),
    "momentum": (_set("inner_optimizer.momentum", 0.9), "inner_optimizer.momentum"),
    "lr-nan": (_set("inner_optimizer.lr", float("nan")), "inner_optimizer.lr"),
    "encoder-level-9": (_set("encoder.level", 9), "encoder.level"),
    "encoder-level-2-mlp": (_set("encoder.level", 2), "encoder.level"),
    "encoder-level-string": (_set("encoder.level", "two"), "encoder.level"),
    "name-long": (_set("name", LONG), "name"),
    "results-not-mapping": (_set("results", ["lambda: 500"]), "results[0]"),
    "tags-not-strings": (_set("tags", [1, 2]), "tags"),
}
TENSOR_EDITS = {  # item 11: tensors the task has no use for
    "encoder-on-cartpole": ({"encoder.conv0.weight": torch.zeros(32, 4, 8, 8), "encoder.conv0.bias": torch.zeros(32)},
                            "encoder.conv0"),
    "y-logstd-on-cartpole": ({"y_logstd": torch.zeros(1, 4)}, "y_logstd"),
    "obs-stats-on-cartpole": ({"obs_mean": torch.zeros(8), "obs_var": torch.ones(8)}, "obs_"),
}

BASE_TABLE = {"kind": "table", "title": "t", "datasets": [{"source": "cartpole-2d-k3"}], "distributions": ["lambda"],
              "n_learners": 2, "n_episodes": 2}
TABLES = {  # item 8: malformed table definitions (name -> (YAML text or bytes, text the error line must contain))
    "empty-file": ("", "kind"),
    "a-list": ("- kind: table\n", "kind"),
    "title-missing": ({**BASE_TABLE, "title": None}, "title"),
    "datasets-missing": ({k: v for k, v in BASE_TABLE.items() if k != "datasets"}, "datasets"),
    "datasets-empty": ({**BASE_TABLE, "datasets": []}, "datasets"),
    "datasets-null": ({**BASE_TABLE, "datasets": None}, "datasets"),
    "datasets-string": ({**BASE_TABLE, "datasets": "cartpole-2d-k3"}, "datasets"),
    "dataset-entry-string": ({**BASE_TABLE, "datasets": ["cartpole-2d-k3"]}, "datasets[0]"),
    "dataset-entry-no-source": ({**BASE_TABLE, "datasets": [{"label": "2D"}]}, "source"),
    "dataset-source-int": ({**BASE_TABLE, "datasets": [{"source": 5}]}, "source"),
    "dataset-entry-extra-key": ({**BASE_TABLE, "datasets": [{"source": "cartpole-2d-k3", "k": 3}]}, "label"),
    "distributions-empty": ({**BASE_TABLE, "distributions": []}, "distributions"),
    "distributions-string": ({**BASE_TABLE, "distributions": "lambda"}, "distributions"),
    "distribution-unknown": ({**BASE_TABLE, "distributions": ["lamda"]}, "did you mean `lambda`"),
    "n-learners-two": ({**BASE_TABLE, "n_learners": "two"}, "n_learners"),
    "n-learners-negative": ({**BASE_TABLE, "n_learners": -5}, "n_learners"),
    "n-learners-bool": ({**BASE_TABLE, "n_learners": True}, "n_learners"),
    "n-learners-float": ({**BASE_TABLE, "n_learners": 2.5}, "n_learners"),
    "n-episodes-zero": ({**BASE_TABLE, "n_episodes": 0}, "n_episodes"),
    "seed-negative": ({**BASE_TABLE, "seed": -1}, "seed"),
    "notes-string": ({**BASE_TABLE, "notes": "a note"}, "notes"),
    "random-agent-string": ({**BASE_TABLE, "random_agent": "yes"}, "random_agent"),
    "non-utf8": (b"kind: table\ntitle: \xff\xfe\n", "UTF-8"),
    "grid-missing": ({**BASE_TABLE, "kind": "arch-grid"}, "grid"),
    "grid-int": ({**BASE_TABLE, "kind": "arch-grid", "grid": 5}, "grid"),
    "grid-repeats": ({**BASE_TABLE, "kind": "arch-grid", "grid": "h=64,64"}, "repeats"),
    "tasks-empty": ({"kind": "random-agent", "title": "t", "tasks": []}, "tasks"),
    "task-unknown": ({"kind": "random-agent", "title": "t", "tasks": ["cartpole-0d"]}, "unknown task"),
    "rows-mapping": ({"kind": "comparison", "title": "t", "rows": {"a": 1}, "columns": ["c"]}, "rows"),
    "row-without-label": ({"kind": "comparison", "title": "t", "rows": [{"cells": {}}], "columns": ["c"]}, "label"),
    "datasets-repeated": ({**BASE_TABLE, "datasets": [{"source": "cartpole-2d-k3"}] * 2}, "repeats `cartpole-2d-k3`"),
    "distributions-repeated": ({**BASE_TABLE, "distributions": ["lambda", "lambda"]}, "repeats `lambda`"),
    "learner-malformed": ({**BASE_TABLE, "kind": "arch-grid", "grid": "h=32", "learner": "mlp(L=two)"}, "L"),
    # item 9: sizes a table can ask for, refused before the first cell runs
    "n-learners-huge": ({**BASE_TABLE, "n_learners": 100_000_000}, "memory"),
    "n-episodes-huge": ({**BASE_TABLE, "n_episodes": 100_000_000}, "memory"),
}


def _write_tables(d: Path) -> None:
    import yaml

    for name, (content, _) in TABLES.items():
        path = d / f"table-{name}.yaml"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    (d / "table-valid.yaml").write_text(yaml.safe_dump(BASE_TABLE))
    badcard = {**BASE_TABLE, "datasets": [{"source": "./card-observation-shape-int"}]}
    (d / "table-bad-card.yaml").write_text(yaml.safe_dump(badcard))


# name -> (argv, extra environment, text the error line must contain)
CLI = {
    # item 2
    "import-stride0-64GB": (["import", "{d}/huge.pt", "-o", "{d}/out-huge"], {}, "memory"),
    "eval-stride0-64GB": (["eval", "{d}/huge.pt", *FAST], {}, "memory"),
    "import-k-1000000": (["import", "{d}/bigk.pt", "-o", "{d}/out-bigk"], {}, "k = 1000000"),
    "import-stride0-wide": (["import", "{d}/wide.pt", "-o", "{d}/out-wide", "--task", "cartpole-2d"],
                            {"DISTILLHUB_MEMORY_LIMIT": "100G"}, "cartpole-2d needs [k, 8]"),
    # item 8: legacy tensors
    "import-lr-vector": (["import", "{d}/lr-vector.pt", "-o", "{d}/out-lr"], {}, "inner_lr"),
    "eval-lr-vector": (["eval", "{d}/lr-vector.pt", *FAST], {}, "inner_lr"),
    "import-meta": (["import", "{d}/meta.pt", "-o", "{d}/out-meta"], {}, "meta tensor"),
    "import-sparse": (["import", "{d}/sparse.pt", "-o", "{d}/out-sparse"], {}, "sparse"),
    "import-quantized": (["import", "{d}/quantized.pt", "-o", "{d}/out-q"], {}, "quantized"),
    "import-x-vector": (["import", "{d}/x-vector.pt", "-o", "{d}/out-xv"], {}, "[k, *observation]"),
    # item 11: complex x
    "import-complex": (["import", "{d}/complex.pt", "-o", "{d}/out-complex"], {}, "imaginary part"),
    # item 8: an Atari encoder of the wrong shape
    "eval-atari-encoder-shape": (["eval", "{d}/atari-bad-encoder", *FAST], {}, "encoder.conv0.weight"),
    # item 8: an unwritable cache
    "pull-cache-dev-null": (["pull", "rl2sl/cartpole-2d-k3", "--mirror", "{d}/mirror"],
                            {"DISTILLHUB_CACHE": "/dev/null"}, "/dev/null"),
    "pull-cache-is-a-file": (["pull", "rl2sl/cartpole-2d-k3", "--mirror", "{d}/mirror"],
                             {"DISTILLHUB_CACHE": "{d}/a-file"}, "a-file"),
    "eval-cache-is-a-file": (["eval", "rl2sl/cartpole-2d-k3", "--mirror", "{d}/mirror", *FAST],
                             {"DISTILLHUB_CACHE": "{d}/a-file/cache"}, "a-file"),
    "rm-cache-dev-null": (["rm", "rl2sl/cartpole-2d-k3"], {"DISTILLHUB_CACHE": "/dev/null"}, "/dev/null"),
    "pull-cache-read-only": (["pull", "rl2sl/cartpole-2d-k3", "--mirror", "{d}/mirror"],
                             {"DISTILLHUB_CACHE": "/sys/distillhub-test-cache"}, "/sys/distillhub-test-cache"),
    # item 8: --output that cannot be written
    "output-a-folder": (["eval", "cartpole-2d-k3", *FAST, "--output", "{d}"], {}, "is a folder"),
    "output-under-a-file": (["eval", "cartpole-2d-k3", *FAST, "--output", "{d}/a-file/out.txt"], {}, "a-file"),
    "output-read-only": (["eval", "cartpole-2d-k3", *FAST, "--output", "/sys/distillhub-test.txt"], {}, "--output"),
    "output-full-device": (["eval", "cartpole-2d-k3", *FAST, "--output", "/dev/full"], {}, "character device"),
    "table-output-a-folder": (["table", "{d}/table-valid.yaml", "--output", "{d}"], {}, "is a folder"),
    # item 8: option values
    "seed-negative": (["eval", "cartpole-2d-k3", "--seed", "-1", *FAST], {}, "--seed"),
    "table-seed-negative": (["table", "{d}/table-tasks-empty.yaml", "--seed", "-1"], {}, "--seed"),
    "device-bogus": (["eval", "cartpole-2d-k3", "--device", "bogus", *FAST], {}, "device `bogus`"),
    "device-meta": (["eval", "cartpole-2d-k3", "--device", "meta", *FAST], {}, "device `meta`"),
    "arch-grid-repeats": (["eval", "cartpole-2d-k3", "--arch-grid", "h=64,64", *FAST], {}, "repeats 64"),
    "memory-limit-malformed": (["eval", "cartpole-2d-k3", "--memory-limit", "lots", *FAST], {}, "--memory-limit"),
    "memory-env-malformed": (["eval", "cartpole-2d-k3", *FAST], {"DISTILLHUB_MEMORY_LIMIT": "lots"},
                             "DISTILLHUB_MEMORY_LIMIT"),
    # item 8: names over 255 bytes
    "eval-name-long": (["eval", LONG, *FAST], {}, "255"),
    "eval-path-long": (["eval", "./" + LONG + "/x.pt", *FAST], {}, "255"),
    "import-out-long": (["import", "{d}/good.pt", "-o", "{d}/" + LONG], {}, "255"),
    "import-name-long": (["import", "{d}/good.pt", "--name", LONG], {}, "255"),
    "pull-name-long": (["pull", LONG], {}, "255"),
    # item 8: card fields of the wrong type, through eval, push and table
    "eval-card-action-space-list": (["eval", "{d}/card-action-space-list", *FAST], {}, "task.action_space"),
    "eval-card-env-kwargs-list": (["eval", "{d}/card-env-kwargs-list", *FAST], {}, "task.env_kwargs"),
    "push-card-observation-shape-int": (["push", "{d}/card-observation-shape-int", "--to", "hf://org/repo"],
                                        {"HF_ENDPOINT": "http://127.0.0.1:9", "HF_TOKEN": "hf_test"},
                                        "task.observation_shape"),
    "push-card-action-space-string": (["push", "{d}/card-action-space-string", "--to", "hf://org/repo"],
                                      {"HF_ENDPOINT": "http://127.0.0.1:9", "HF_TOKEN": "hf_test"}, "task.action_space"),
    "table-card-observation-shape-int": (["table", "{d}/table-bad-card.yaml"], {}, "task.observation_shape"),
    # item 9: sizes refused with the estimate and the limit, before anything is allocated
    "agents-1e8": (["eval", "cartpole-2d-k3", "--agents", "100000000", "--episodes", "2", "--no-progress"], {}, "memory"),
    "episodes-1e8": (["eval", "cartpole-2d-k3", "--agents", "2", "--episodes", "100000000", "--no-progress"], {},
                     "memory"),
    "random-agent-1e8": (["eval", "cartpole-2d-k3", "--agents", "100000", "--episodes", "100000", "--random-agent",
                          "--no-progress"], {}, "memory"),
    "grid-h-1e9": (["eval", "cartpole-2d-k3", "--arch-grid", "h=1000000000", *FAST], {}, "memory"),
    "grid-L-1e6": (["eval", "cartpole-2d-k3", "--arch-grid", "L=1000000", *FAST], {}, "memory"),
    "grid-L-range-1e9": (["eval", "cartpole-2d-k3", "--arch-grid", "L=0..1000000000", *FAST], {}, "at most 1024"),
    "grid-second-cell-huge": (["eval", "cartpole-2d-k3", "--arch-grid", "h=32,1000000000", *FAST], {}, "memory"),
    "dist-h-1e9": (["eval", "cartpole-2d-k3", "--dist", "mlp(h=1000000000)", *FAST], {}, "memory"),
    "dist-L-1e18": (["eval", "cartpole-2d-k3", "--dist", "mlp(L=1000000000000000000)", *FAST], {}, "memory"),
    "memory-limit-flag": (["eval", "cartpole-2d-k3", "--memory-limit", "1K", *FAST], {}, "limit of 1.0 KB"),
    "memory-limit-env": (["eval", "cartpole-2d-k3", *FAST], {"DISTILLHUB_MEMORY_LIMIT": "1K"}, "limit of 1.0 KB"),
    "memory-limit-import": (["import", "{d}/good.pt", "-o", "{d}/out-mem", "--memory-limit", "10"], {}, "memory"),
    # item 11
    "arch-grid-empty": (["eval", "cartpole-2d-k3", "--arch-grid", "", *FAST], {}, "--arch-grid"),
    "eval-empty-name": (["eval", "", *FAST], {}, "DATASET is empty"),
}
for _name, (_, _needle) in CARD_EDITS.items():
    CLI.setdefault(f"eval-card-{_name}", (["eval", f"{{d}}/card-{_name}", *FAST], {}, _needle))
for _name, (_, _needle) in TENSOR_EDITS.items():
    CLI[f"eval-tensors-{_name}"] = (["eval", f"{{d}}/tensors-{_name}", *FAST], {}, _needle)
for _name, (_, _needle) in TABLES.items():
    CLI[f"table-{_name}"] = (["table", f"{{d}}/table-{_name}.yaml", "--no-progress"], {}, _needle)

FORK_SERVER = fork_server(
    "argv, env = job",
    "os.environ.update(env)",
    "resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))  # a regression fails, it does not swap",
    "signal.alarm(120)",
)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hardening")
    _legacy_files(d)
    (d / "a-file").write_text("not a folder\n")
    (d / "mirror").mkdir()
    for name, (edit, _) in CARD_EDITS.items():
        _card_folder(d, f"card-{name}", edit)
    for name, (tensors, _) in TENSOR_EDITS.items():
        _card_folder(d, f"tensors-{name}", tensors=tensors)
    _atari_folder(d, "atari-bad-encoder", conv0_shape=(32, 4, 4, 4))
    _write_tables(d)
    return d


@pytest.fixture(scope="module")
def cli_runs(inputs, tmp_path_factory):
    if not hasattr(os, "fork"):
        pytest.skip("the CLI cases run in a fork server (POSIX)")
    out = tmp_path_factory.mktemp("hardening-cli")
    cache = tmp_path_factory.mktemp("hardening-cache")
    # a fixed memory limit, so the refusals do not depend on this machine's memory (the default is tested below)
    base = {"DISTILLHUB_CACHE": str(cache), "DISTILLHUB_MEMORY_LIMIT": "4G"}
    jobs = {name: ([a.replace("{d}", str(inputs)) for a in argv],
                   {**base, **{k: v.replace("{d}", str(inputs)) for k, v in env.items()}})
            for name, (argv, env, _) in CLI.items()}
    env = {k: v for k, v in os.environ.items() if k not in ("DISTILLHUB_DEBUG", "DISTILLHUB_MEMORY_LIMIT")}
    proc = subprocess.run([sys.executable, "-c", FORK_SERVER, json.dumps(jobs), str(out)], cwd=inputs, env=env,
                          capture_output=True, text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {name: (int((out / f"{name}.rc").read_text()), (out / f"{name}.out").read_text(),
                   (out / f"{name}.err").read_text()) for name in jobs}


def _readonly_sys() -> bool:
    try:
        open("/sys/distillhub-probe", "w").close()
    except OSError:
        return True
    os.remove("/sys/distillhub-probe")
    return False


@pytest.mark.parametrize("case", list(CLI))
def test_cli_bad_input_is_one_line_exit_2(cli_runs, case):
    if "/sys/" in " ".join(CLI[case][0]) + " ".join(CLI[case][1].values()) and not _readonly_sys():
        pytest.skip("/sys is writable here")
    rc, out, err = cli_runs[case]
    argv, _, needle = CLI[case]
    assert "Traceback" not in err and "Traceback" not in out, err[-3000:]
    assert rc == 2, err[-3000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"distillhub {argv[0]}: error: ")
    assert needle in lines[0], lines[0]


def test_cli_memory_refusals_name_estimate_and_limit(cli_runs):
    for case in ("agents-1e8", "episodes-1e8", "grid-h-1e9", "grid-L-1e6", "dist-h-1e9", "import-stride0-64GB"):
        line = cli_runs[case][2]
        assert "needs about" in line and "above the limit of" in line, line


def test_cli_failed_imports_write_nothing(cli_runs, inputs):
    for case in CLI:
        if case.startswith("import-"):
            assert cli_runs[case][0] == 2
    assert not [p.name for p in inputs.iterdir() if p.name.startswith("out-")]


# ------------------------------------------------------------------------------------------ item 2
def test_stride0_legacy_file_refused_before_materialising(inputs, monkeypatch):
    monkeypatch.setenv("DISTILLHUB_MEMORY_LIMIT", "1G")
    with pytest.raises(MemoryLimitError) as info:
        import_legacy(inputs / "huge.pt")
    assert info.value.needed > 60e9 and info.value.limit == 10**9
    with pytest.raises(MemoryLimitError):
        import_legacy(inputs / "wide.pt", task="cartpole-2d")


def test_legacy_k_beyond_max_refused(inputs):
    with pytest.raises(InvalidDatasetError, match="k = 1000000") as info:
        import_legacy(inputs / "bigk.pt")
    assert info.value.field == "x"


def test_legacy_observation_shape_checked_against_the_given_task(inputs):
    with pytest.raises(InvalidDatasetError, match=r"cartpole-3d needs \[k, 12\]"):
        import_legacy(inputs / "good.pt", task="cartpole-3d")


def test_safetensors_file_above_the_limit_refused_unread(tmp_path, monkeypatch):
    import distillhub.dataset as dataset_mod

    def fail(*a, **k):
        raise AssertionError("the file was read")

    monkeypatch.setattr(dataset_mod, "sha256_file", fail)
    with memory_limit_of(100), pytest.raises(MemoryLimitError, match="dataset.safetensors"):
        Dataset.load(BUNDLED)


def test_safetensors_header_checked_before_tensors_are_read(tmp_path, monkeypatch):
    folder = _card_folder(tmp_path, "wrong-x", tensors={"x": torch.zeros(3, 7)})
    import safetensors

    real = safetensors.safe_open

    class Spy:
        def __init__(self, *a, **k):
            self.f = real(*a, **k)

        def __enter__(self):
            inner = self.f.__enter__()
            return type("F", (), {"keys": inner.keys, "get_slice": inner.get_slice,
                                  "get_tensor": lambda _, k: pytest.fail(f"read tensor {k}")})()

        def __exit__(self, *exc):
            return self.f.__exit__(*exc)

    monkeypatch.setattr(safetensors, "safe_open", Spy)
    with pytest.raises(InvalidDatasetError, match=r"`x` is declared \[3, 7\]"):
        Dataset.load(folder)


def test_limits_parse_and_scope(monkeypatch):
    assert parse_size("8G") == 8 * 10**9 and parse_size("512MiB") == 512 * 2**20 and parse_size("2e9") == 2 * 10**9
    for bad in ("", "lots", "-1G", "0", "1Q", "nan", True):
        with pytest.raises(InvalidArgumentError):
            parse_size(bad)
    monkeypatch.delenv("DISTILLHUB_MEMORY_LIMIT", raising=False)
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    assert memory_limit()[0] == total // 2
    monkeypatch.setenv("DISTILLHUB_MEMORY_LIMIT", "3G")
    assert memory_limit()[0] == 3 * 10**9
    with memory_limit_of("1M"):
        assert memory_limit() == (10**6, "--memory-limit")
        with pytest.raises(MemoryLimitError, match=r"about 2\.0 MB .* limit of 1\.0 MB"):
            check_memory(2e6, "this")
    assert memory_limit()[0] == 3 * 10**9


# ------------------------------------------------------------------------------------------ item 7
def _extreme_dataset(lr=1e30) -> Dataset:
    """Values no dataset file may hold since issue 37 (an inner lr above 1e4 is refused when a dataset is made or
    loaded), set on a dataset after it was made: what the evaluator does with learners that diverge anyway."""
    g = torch.Generator().manual_seed(0)
    ds = Dataset.from_tensors(torch.randn(3, 8, generator=g) * 1e10, torch.randn(3, 4, generator=g) * 1e10, 1.0,
                              cartpole_task(2), name="test/extreme", provenance={"kind": "test"})
    ds.inner_lr = torch.tensor(float(lr))
    ds.card.meta["inner_optimizer"]["lr"] = float(lr)
    return ds


def test_learners_trained_to_nan_get_no_score():
    res = evaluate(_extreme_dataset(), "lambda", n_learners=4, n_episodes=2)
    assert np.isnan(res.scores).all()
    row = res.row()
    assert math.isnan(row["mean"]) and math.isnan(row["std"]) and math.isnan(row["iqm"])
    assert "4 of 4 learners not finite" in row["note"] and "parameters" in row["note"]
    df = dh.evaluate(_extreme_dataset(), "lambda", n_learners=3, n_episodes=2)
    assert math.isnan(df["mean"].iloc[0]) and "not finite" in df["note"].iloc[0]


def test_partly_diverged_cell_scores_only_the_learners_that_act():
    ds = dh.load("cartpole-2d-k3")
    sane, wild = LearnerSpec(), LearnerSpec(gain=1e30)
    mixed = Distribution("mixed", lambda n, g: [sane] * (n - 1) + [wild])
    res = evaluate(ds, mixed, n_learners=4, n_episodes=3)
    assert np.isnan(res.scores[3]) and np.isfinite(res.scores[:3]).all()
    assert res.row()["mean"] == pytest.approx(float(np.mean(res.scores[:3])))
    assert "1 of 4 learners not finite" in res.row()["note"] and "left out of" in res.row()["note"]


def test_policy_with_nonfinite_logits_cannot_act():
    task = cartpole_task(2)

    def policy(obs):
        logits = torch.zeros(*obs.shape[:2], 4)
        logits[1] = float("inf")
        logits[2, :, 0] = float("nan")
        return logits

    s = score_policies(policy, task, 3, 4, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(s[0]) and torch.isnan(s[1]) and torch.isnan(s[2])
    stats = summarize(s.double().numpy())
    assert stats["mean"] == pytest.approx(float(s[0])) and stats["std"] == 0.0


class _Const(torch.nn.Module):
    def __init__(self, value):
        super().__init__()
        self.lin, self.value = torch.nn.Linear(8, 4), value

    def forward(self, x):
        return self.lin(x) * 0 + self.value


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_score_of_a_model_that_outputs_nonfinite_logits_is_not_a_score(value):
    df = dh.score([_Const(value), _Const(0.0)], "cartpole-2d-k3", episodes=4)
    assert math.isnan(df["mean"].iloc[0]) and "NaN/Inf logits" in df["note"].iloc[0]
    assert df["mean"].iloc[1] > 0 and df["note"].iloc[1] == ""


def test_score_of_a_model_with_nan_parameters_is_not_a_score():
    model = torch.nn.Linear(8, 4)
    with torch.no_grad():
        model.weight[0, 0] = float("nan")
    df = dh.score(model, "cartpole-2d-k3", episodes=4)
    assert math.isnan(df["mean"].iloc[0]) and "weight" in df["note"].iloc[0]


# ------------------------------------------------------------------------------------------ item 10
class _Tuple(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.lin = torch.nn.Linear(8, 4)

    def forward(self, x):
        return (self.lin(x),)


class _None(_Tuple):
    def forward(self, x):
        return None


class _Ints(_Tuple):
    def forward(self, x):
        return self.lin(x).long()


def _ds():
    return dh.load("cartpole-2d-k3")


API = {  # name -> (call, error class, text the message must contain)
    "train-input-size": (lambda: dh.train(torch.nn.Linear(7, 4), _ds()), InvalidModelError, "x of shape [3, 8]"),
    "train-returns-tuple": (lambda: dh.train(_Tuple(), _ds()), InvalidModelError, "returned tuple"),
    "train-returns-none": (lambda: dh.train(_None(), _ds()), InvalidModelError, "returned NoneType"),
    "train-batchnorm": (lambda: dh.train(torch.nn.Sequential(torch.nn.Linear(8, 4), torch.nn.BatchNorm1d(4)), _ds()),
                        InvalidModelError, "BatchNorm1d"),
    "train-float64": (lambda: dh.train(torch.nn.Linear(8, 4).double(), _ds()), InvalidModelError, "torch.float64"),
    "train-not-a-module": (lambda: dh.train([lambda x: x], _ds()), InvalidModelError, "torch.nn.Module"),
    "score-output-shape": (lambda: dh.score(torch.nn.Linear(8, 3), _ds(), episodes=2), InvalidModelError, "to [2, 3]"),
    "score-flat-output": (lambda: dh.score(torch.nn.Sequential(torch.nn.Linear(8, 4), torch.nn.Flatten(0)), _ds(),
                                           episodes=2), InvalidModelError, "to [8]"),
    "score-integer-logits": (lambda: dh.score(_Ints(), _ds(), episodes=2), InvalidModelError, "torch.int64"),
    "score-input-size": (lambda: dh.score(torch.nn.Linear(7, 4), _ds(), episodes=2), InvalidModelError, "failed on x"),
    "score-returns-tuple": (lambda: dh.score(_Tuple(), _ds(), episodes=2), InvalidModelError, "returned tuple"),
    "score-float64": (lambda: dh.score(torch.nn.Linear(8, 4).double(), _ds(), episodes=2), InvalidModelError,
                      "float64"),
    "score-episodes-negative": (lambda: dh.score(torch.nn.Linear(8, 4), _ds(), episodes=-1), InvalidArgumentError,
                                "episodes"),
    "score-episodes-float": (lambda: dh.score(torch.nn.Linear(8, 4), _ds(), episodes=2.5), InvalidArgumentError,
                             "episodes"),
    "score-seed-negative": (lambda: dh.score(torch.nn.Linear(8, 4), _ds(), episodes=2, seed=-1), InvalidArgumentError,
                            "seed"),
    "score-device-bogus": (lambda: dh.score(torch.nn.Linear(8, 4), _ds(), episodes=2, device="bogus"),
                           InvalidArgumentError, "bogus"),
    "score-episodes-huge": (lambda: dh.score(torch.nn.Linear(8, 4), _ds(), episodes=10**12), MemoryLimitError,
                            "memory"),
    "evaluate-n-learners-0": (lambda: dh.evaluate(_ds(), n_learners=0, n_episodes=2), InvalidArgumentError,
                              "n_learners"),
    "evaluate-n-learners-negative": (lambda: dh.evaluate(_ds(), n_learners=-1, n_episodes=2), InvalidArgumentError,
                                     "n_learners"),
    "evaluate-n-learners-float": (lambda: dh.evaluate(_ds(), n_learners=2.5, n_episodes=2), InvalidArgumentError,
                                  "2.5"),
    "evaluate-n-learners-bool": (lambda: dh.evaluate(_ds(), n_learners=True, n_episodes=2), InvalidArgumentError,
                                 "n_learners"),
    "evaluate-n-episodes-0": (lambda: dh.evaluate(_ds(), n_learners=2, n_episodes=0), InvalidArgumentError,
                              "n_episodes"),
    "evaluate-seed-negative": (lambda: dh.evaluate(_ds(), n_learners=2, n_episodes=2, seed=-1), InvalidArgumentError,
                               "seed"),
    "evaluate-device-bogus": (lambda: dh.evaluate(_ds(), n_learners=2, n_episodes=2, device="bogus"),
                              InvalidArgumentError, "bogus"),
    "evaluate-no-distribution": (lambda: dh.evaluate(_ds(), [], n_learners=2, n_episodes=2), InvalidSpecError,
                                 "distribution"),
    "evaluate-unknown-string": (lambda: dh.evaluate(_ds(), "lamda", n_learners=2, n_episodes=2), UnknownNameError,
                                "`lamda`"),
    "evaluate-grid-n-learners-0": (lambda: dh.evaluate_grid(_ds(), "h=32", n_learners=0, n_episodes=2),
                                   InvalidArgumentError, "n_learners"),
    "evaluate-grid-h-huge": (lambda: dh.evaluate_grid(_ds(), "h=1000000000", n_learners=2, n_episodes=2),
                             MemoryLimitError, "memory"),
    "evaluate-max-envs-0": (lambda: evaluate(_ds(), n_learners=2, n_episodes=2, max_envs=0), InvalidArgumentError,
                            "max_envs"),
    "load-empty": (lambda: dh.load(""), InvalidArgumentError, "empty"),
    "load-name-long": (lambda: dh.load(LONG), InvalidArgumentError, "255"),
    "load-not-a-name": (lambda: dh.load(3), InvalidArgumentError, "int"),
}


@pytest.mark.parametrize("case", list(API))
def test_api_bad_input_is_a_distillhub_error(case):
    call, cls, needle = API[case]
    with pytest.raises(cls) as info:
        call()
    assert isinstance(info.value, DistillhubError)
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_evaluate_with_one_distribution_as_a_string():
    df = dh.evaluate(_ds(), "lambda", n_learners=2, n_episodes=2)
    assert list(df["distribution"]) == ["lambda"]
    df = dh.evaluate(_ds(), "mlp(L=1,h=16)", n_learners=2, n_episodes=2)
    assert list(df["distribution"]) == ["mlp(L=1,h=16,act=tanh,init=orthogonal)"]


def test_train_batchnorm_in_eval_mode_and_good_modules_still_train():
    ds = _ds()
    net = torch.nn.Sequential(torch.nn.Linear(8, 4), torch.nn.BatchNorm1d(4)).eval()
    trained = dh.train(net, ds)
    assert not torch.equal(trained[0].weight, net[0].weight)


# ------------------------------------------------------------------------------------------ item 11
@pytest.mark.parametrize("case", list(CARD_EDITS))
def test_card_of_wrong_type_or_contradiction_refused_naming_the_field(inputs, case):
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(inputs / f"card-{case}")
    assert CARD_EDITS[case][1] in str(info.value)
    assert info.value.field.startswith(CARD_EDITS[case][1].split("[")[0])


@pytest.mark.parametrize("case", list(TENSOR_EDITS))
def test_tensors_the_task_has_no_use_for_refused(inputs, case):
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(inputs / f"tensors-{case}")
    assert info.value.field.startswith(TENSOR_EDITS[case][1])


def test_atari_encoder_checked_against_its_level_and_shapes(inputs, tmp_path):
    with pytest.raises(InvalidDatasetError, match=r"encoder.conv0.weight.*\[32, 4, 8, 8\]"):
        Dataset.load(inputs / "atari-bad-encoder")
    good = Dataset.load(_atari_folder(tmp_path, "good"))
    assert good.card.meta["encoder"]["level"] == 1


def test_complex_legacy_x_refused(inputs):
    with pytest.raises(InvalidDatasetError, match="imaginary part") as info:
        import_legacy(inputs / "complex.pt")
    assert info.value.field == "x"


@pytest.mark.parametrize("text", ["", "h=64,64", "L=1,1", "L=0..5000", "h=1..1" + "0" * 400, "L=0..5,L=1"])
def test_arch_grid_malformed(text):
    with pytest.raises(InvalidSpecError):
        parse_arch_grid(text)


def test_every_registered_and_bundled_card_still_loads():
    from distillhub.registry import bundled_names, load_dataset
    from distillhub.registry.index import load_index

    assert load_index()
    for name in bundled_names():
        load_dataset(name).validate()


def test_error_messages_are_one_line_whatever_the_data(tmp_path):
    """Found by tests/test_fuzz.py: a tensor named "\\n" put a newline into the error line."""
    torch.save({"\n\x1b[2J": torch.zeros(1)}, tmp_path / "keys.pt")
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(tmp_path / "keys.pt")
    text = str(info.value)
    assert "\n" not in text and "\x1b" not in text and "\\n\\x1b[2J" in text
    assert str(InvalidSpecError("a\r\nb")) == "a\\r\\nb"
