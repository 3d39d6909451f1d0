"""Pictures (issue 15): every plot kind renders headless to a PNG of the stated size; bad output paths
and inputs are one line and exit code 2; push/pull carry a dataset's preview with its card."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest
import torch
from matplotlib.image import imread

from distillhub.cli import main
from distillhub.dataset import Dataset
from distillhub.errors import OutputPathError
from distillhub.families.atari import atari_task
from distillhub.plots import (
    PREVIEW_FILE,
    card_text_with_preview,
    check_png_path,
    curves_figure,
    dataset_figure,
    figure_pixels,
    mujoco_observation_names,
    save_figure,
    table_figure,
    table_plot_from_results,
)
from distillhub.registry import load_dataset

ROOT = Path(__file__).resolve().parents[1]
RUNS = ROOT / "eval" / "distillation"
RESULTS = ROOT / "eval" / "results"


def _atari(level: int, game: str = "Pong", k: int = 4) -> Dataset:
    from distillhub.policies import init_encoder

    g = torch.Generator().manual_seed(level)
    task = atari_task(game)
    enc = {name: p.detach() for name, p in init_encoder(level, g).items()}
    ds = Dataset.from_tensors(torch.rand(k, 4, 84, 84, generator=g), torch.randn(k, task.n_actions, generator=g), 0.02,
                              task, name=f"{game.lower()}-test-l{level}", provenance={"kind": "test"}, extras=enc)
    ds.card.meta["encoder"] = {"level": level, "architecture": "alpha_a" if level else None}
    return ds


def _assert_png(path: Path, size: tuple[int, int]) -> None:
    """A PNG of exactly ``size`` (width, height) pixels that is not one flat colour."""
    assert path.is_file() and path.stat().st_size > 1000
    img = imread(path)
    assert (img.shape[1], img.shape[0]) == size
    assert float(img[..., :3].std()) > 0.01  # something is drawn


DATASETS = {
    "cartpole-1d": lambda: load_dataset("cartpole-1d-k2"),
    "cartpole-5d": lambda: load_dataset("cartpole-5d-k6"),
    "mujoco-reacher": lambda: load_dataset("reacher-k64"),
    "atari-full": lambda: _atari(0),
    "atari-l4-centipede": lambda: _atari(4, "Centipede", k=10),
    "atari-l2": lambda: _atari(2),
}


@pytest.mark.parametrize("case", list(DATASETS))
def test_dataset_figure_renders_headless(case, tmp_path):
    backend = matplotlib.get_backend()
    ds = DATASETS[case]()
    fig = ds.plot()
    path = save_figure(fig, tmp_path / "p.png")
    _assert_png(path, figure_pixels(fig))
    assert figure_pixels(fig)[0] >= 800  # README width
    assert matplotlib.get_backend() == backend  # nothing global was switched
    texts = " ".join(t.get_text() for ax in fig.axes for t in [ax.title, *ax.get_xticklabels(), *ax.get_yticklabels()])
    title = fig.get_suptitle()
    assert ds.name in title and f"{float(ds.inner_lr):.4g}" in title
    if ds.task.family == "atari":
        assert "NOOP" in texts and "FIRE" in texts  # ale-py's names of the minimal action set
        assert (f"encoder(x), level {ds.card.meta['encoder']['level']}" in texts) == bool(ds.card.meta["encoder"]["level"])
    if ds.task.family == "mujoco":
        assert "cos θ1" in texts and "tip−target z" in texts


def test_cartpole_instances_are_capped_and_say_so():
    ds = load_dataset("cartpole-2d-k3")
    big = Dataset.from_tensors(ds.x.repeat(4, 1), ds.y.repeat(4, 1), ds.inner_lr, ds.task, name="big",
                               provenance={"kind": "test"})
    assert "first 8 of 12 shown" in dataset_figure(big).get_suptitle()
    assert "shown" not in dataset_figure(ds).get_suptitle()


def test_mujoco_std_is_the_one_step_log_std():
    ds = load_dataset("reacher-k64")
    a = ds.task.n_actions
    expected = torch.exp(2 * ds.inner_lr * ds.extras["y_logstd"].reshape(-1) / a)
    from distillhub.policies import GaussianLearner  # noqa: F401 - the formula's source

    fig = ds.plot()
    bars = [p.get_height() for ax in fig.axes if ax.get_title() == "shared std of every action" for p in ax.patches]
    assert np.allclose(bars, expected.numpy(), rtol=1e-5)


def test_observation_names_fall_back_to_indices():
    from distillhub.families.mujoco import mujoco_task

    assert mujoco_observation_names(mujoco_task("Hopper"))[:2] == ["z", "angle"]
    assert len(mujoco_observation_names(mujoco_task("Reacher", "v5"))) == 10
    assert mujoco_observation_names(mujoco_task("Humanoid"))[375] == "obs[375]"
    assert mujoco_observation_names(mujoco_task("Ant", "v5"))[0] == "obs[0]"  # v5 adds contact forces


def _long(rows, cols, **extra):
    g = np.random.default_rng(0)
    return pd.DataFrame([{"dataset": r, "distribution": c, "mean": float(g.normal(100, 50)), "std": 5.0, **extra}
                         for r in rows for c in cols])


def test_table_figures(tmp_path):
    heat = table_figure(_long(["1D k=2", "2D k=3"], ["lambda", "xe"]), kind="table", title="Table 1")
    grid = pd.DataFrame([{"L": L, "h": h, "mean": 90.0 + L * h, "std": 1.0} for L in range(3) for h in (32, 64)])
    bars_long = pd.concat([_long(["Ant-v4"], ["Random", "Full distillation (authors')"]),
                           _long(["Reacher-v4"], ["Random", "RL (PPO)", "paper: RL"])]).assign(
        std=lambda d: d["std"].where(d["distribution"] != "paper: RL"))
    figs = {"table": heat, "grid": table_figure(grid, kind="arch-grid", title="Table 5"),
            "bars": table_figure(bars_long, kind="comparison", title="Table 4",
                                 order=["Random", "RL (PPO)", "Full distillation (authors')", "paper: RL"])}
    for name, fig in figs.items():
        _assert_png(save_figure(fig, tmp_path / f"{name}.png"), figure_pixels(fig))
    assert [t.get_text() for t in figs["grid"].axes[0].get_yticklabels()] == ["L=0", "L=1", "L=2"]
    assert [t.get_text() for t in figs["bars"].legends[0].get_texts()] == \
        ["Random", "RL (PPO)", "Full distillation (authors')", "paper: RL"]
    assert table_figure(_long(["cartpole-1d"], ["random-agent"]), kind="random-agent") is None
    assert table_figure(pd.DataFrame({"method": ["x"], "seconds": [1.0]}), kind="cost") is None


@pytest.mark.parametrize("name", ["table1", "table4", "table5"])
def test_table_plots_from_saved_results(name, tmp_path):
    from distillhub.experiments import load_experiment

    shutil.copy(RESULTS / f"{name}.csv", tmp_path)
    png = table_plot_from_results(load_experiment(ROOT / "eval" / f"{name}.yaml"), tmp_path)
    assert png == tmp_path / f"{name}.png"
    _assert_png(png, (imread(png).shape[1], imread(png).shape[0]))


def test_curves_figure_overlays_runs(tmp_path):
    runs = [RUNS / "cartpole-1d-k2", RUNS / "cartpole-2d-k3", RUNS / "atari-ppo-pong"]  # PPO logs `epoch`
    fig = curves_figure(runs)
    _assert_png(save_figure(fig, tmp_path / "c.png"), figure_pixels(fig))
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [r.name for r in runs]
    assert len(fig.axes) == 4 and fig.axes[3].get_xlabel() == "wall time (s)"


def test_cli_show_plot_curves_and_table_plot_only(tmp_path, capsys):
    assert main(["show", "cartpole-2d-k3", "--plot", "-o", str(tmp_path / "cp.png")]) == 0
    w, h = map(int, re.search(r"\((\d+) x (\d+) px\)", capsys.readouterr().out).groups())
    _assert_png(tmp_path / "cp.png", (w, h))
    assert main(["show", str(ROOT / "distillhub/data/reacher-k64"), "--plot", "-o", str(tmp_path / "r.png")]) == 0
    assert main(["curves", str(RUNS / "cartpole-1d-k2"), str(RUNS / "reacher-k64"), "-o", str(tmp_path / "c.png")]) == 0
    assert "2 run(s)" in capsys.readouterr().out
    shutil.copy(RESULTS / "table5.csv", tmp_path)
    assert main(["table", str(ROOT / "eval/table5.yaml"), "--plot-only", "--results-dir", str(tmp_path)]) == 0
    assert (tmp_path / "table5.png").is_file()


def _bad_inputs(d: Path) -> dict[str, tuple[list[str], str]]:
    (d / "no-tensors").mkdir()
    (d / "no-tensors" / "README.md").write_text("---\nname: x\n---\n")
    (d / "read-only").mkdir()
    os.chmod(d / "read-only", 0o555)
    (d / "not-a-run").mkdir()
    return {  # name -> (argv, text the one error line must contain)
        "plot-folder-without-tensors": (["show", str(d / "no-tensors"), "--plot", "-o", str(d / "x.png")],
                                        "dataset.safetensors is missing"),
        "plot-into-missing-folder": (["show", "cartpole-2d-k3", "--plot", "-o", str(d / "absent" / "x.png")],
                                     f"the folder {d / 'absent'} does not exist"),
        "plot-into-read-only-folder": (["show", "cartpole-2d-k3", "--plot", "-o", str(d / "read-only" / "x.png")],
                                       "is read-only"),
        "plot-not-png": (["show", "cartpole-2d-k3", "--plot", "-o", str(d / "x.jpg")], "name a .png file"),
        "output-without-plot": (["show", "cartpole-2d-k3", "-o", str(d / "x.png")], "add --plot"),
        "curves-not-a-run": (["curves", str(d / "not-a-run"), "-o", str(d / "c.png")], "has no curves.csv"),
        "curves-into-read-only-folder": (["curves", str(RUNS / "cartpole-1d-k2"), "-o", str(d / "read-only/c.png")],
                                         "is read-only"),
        "plot-only-without-results": (["table", str(ROOT / "eval/table1.yaml"), "--plot-only", "--results-dir",
                                       str(d / "not-a-run")], "run `distillhub table"),
    }


def test_bad_inputs_are_one_line_exit_2(tmp_path, capsys):
    cases = _bad_inputs(tmp_path)
    for name, (argv, needle) in cases.items():
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (name, err)
        assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err, (name, err)
    assert not list((tmp_path / "read-only").iterdir())  # nothing half-written
    assert isinstance(OutputPathError("x"), OSError)
    with pytest.raises(OutputPathError):
        check_png_path(tmp_path / "absent" / "y.png")


def test_bad_output_through_the_real_cli(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "distillhub", "show", "cartpole-2d-k3", "--plot", "-o",
                           str(tmp_path / "absent" / "x.png")], capture_output=True, text=True, timeout=120, cwd=ROOT, check=False)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "does not exist" in proc.stderr, proc.stderr


def test_card_text_with_preview_is_idempotent():
    text = (ROOT / "distillhub/data/cartpole-2d-k3/README.md").read_text()
    assert card_text_with_preview(text) == text  # the bundled card links its committed preview
    bare = text.replace(f"![preview: the dataset's instances and their labels]({PREVIEW_FILE})\n\n", "")
    assert bare != text and card_text_with_preview(bare) == text
    assert card_text_with_preview("no heading").startswith("\n![")


def test_bundled_previews_are_committed_small_and_linked():
    from distillhub.registry import bundled_names, bundled_path

    for name in bundled_names():
        png = bundled_path(name) / PREVIEW_FILE
        assert png.is_file() and png.stat().st_size < 100_000, name
        assert f"]({PREVIEW_FILE})" in (bundled_path(name) / "README.md").read_text()
        index_card = ROOT / "cards/distillhub" / f"{name}.md"
        assert f"](../../distillhub/data/{name}/{PREVIEW_FILE})" in index_card.read_text()


# ----------------------------------------------------------------------------------------- Hub previews
@pytest.fixture
def hub(tmp_path, monkeypatch):
    pytest.importorskip("huggingface_hub")
    try:
        from servers import HubServer
    except ImportError:  # run from the project root as a package
        from tests.servers import HubServer
    for k, v in {"HF_TOKEN": "test-token", "HF_XET_CACHE": str(tmp_path / "xet"), "HF_XET_TELEMETRY_ENABLED": "0",
                 "HF_HOME": str(tmp_path / "hf-home")}.items():
        monkeypatch.setenv(k, v)
    with HubServer() as server:
        monkeypatch.setenv("HF_ENDPOINT", server.endpoint)
        yield server


def test_push_writes_the_preview_and_pull_brings_it_back(hub, tmp_path):
    from distillhub.registry.ops import pull, push

    bundled = ROOT / "distillhub/data/cartpole-2d-k3"
    bare = tmp_path / "bare"  # no preview and no link: push draws one and the card gets the link
    bare.mkdir()
    shutil.copy(bundled / "dataset.safetensors", bare)
    linked = (bundled / "README.md").read_text()
    (bare / "README.md").write_text(linked.replace(f"![preview: the dataset's instances and their labels]"
                                                   f"({PREVIEW_FILE})\n\n", ""))
    assert f"]({PREVIEW_FILE})" not in (bare / "README.md").read_text()
    for folder, repo in [(bundled, "t/cp2d"), (bare, "t/bare")]:
        repo, rev = push(folder, f"hf://{repo}")
        ds = pull(f"hf://{repo}@{rev}", progress=False)
        card = (ds.path / "README.md").read_text()
        assert card == linked  # the card embeds the picture; nothing else changed
        png = ds.path / PREVIEW_FILE
        if folder == bundled:
            assert png.read_bytes() == (bundled / PREVIEW_FILE).read_bytes()
        else:
            _assert_png(png, figure_pixels(ds.plot()))
    assert not (bare / PREVIEW_FILE).exists()  # push never writes into the folder it publishes


def test_pull_of_a_card_whose_repo_lacks_the_preview_still_works(hub):
    from distillhub.registry.ops import pull

    bundled = ROOT / "distillhub/data/cartpole-2d-k3"
    rev = hub.commit_files("t/no-png", {f: (bundled / f).read_bytes() for f in ("dataset.safetensors", "README.md")})
    ds = pull(f"hf://t/no-png@{rev}", progress=False)
    assert ds.k == 3 and not (ds.path / PREVIEW_FILE).exists()


def test_a_fidelity_scatter_of_a_cnn_space_colours_by_activation():
    """alpha_a has one shape, so a nature-cnn study's architectures have no depth (NaN): the scatter groups
    them by activation instead of failing on the missing depth."""
    import numpy as np
    import pandas as pd

    from distillhub.plots import fidelity_figure

    archs = pd.DataFrame({"L": [np.nan] * 4, "act": ["relu", "tanh", "relu", "elu"], "one_step": [1.0, 2.0, 3.0, 4.0],
                          "gt_mean": [4.0, 3.0, 2.0, 1.0], "gt_std": [0.1] * 4})
    legend = fidelity_figure(archs).axes[0].get_legend()
    assert legend.get_title().get_text() == "activation"
    assert [t.get_text() for t in legend.get_texts()] == ["elu", "relu", "tanh"]
    mlp = fidelity_figure(archs.assign(L=[0, 1, 1, 2])).axes[0].get_legend()
    assert [t.get_text() for t in mlp.get_texts()] == ["L = 0 (linear)", "L = 1", "L = 2"]
