"""``distillhub table`` kinds built from several sources: ``comparison`` (random agent, a dataset
evaluated now, a run's summary, a quoted paper number) and ``cost`` (runs' own clocks)."""

import json
from pathlib import Path

import pytest
import yaml

from distillhub.errors import DistillhubError
from distillhub.evaluate.tables import render
from distillhub.experiments import convergence_epoch, load_experiment, run_experiment

ROOT = Path(__file__).resolve().parents[1]


def _write_run(folder: Path, **over) -> Path:
    folder.mkdir(parents=True)
    summary = {
        "algorithm": "ppmo", "task": "cartpole-2d", "epochs": 40, "seconds": 20.0, "seconds_per_epoch": 0.5,
        "datapoints": 3, "hardware": "test box", "kshot_seconds_per_learner": 0.001,
        "result": {"distribution": "lambda", "n_learners": 10, "n_episodes": 2, "seed": 0, "mean": 321.0, "std": 12.5},
        "periodic_evaluations": [[0, 20.0], [10, 150.0], [20, 300.0], [30, 340.0], [40, 330.0]],
    }
    summary.update(over)
    (folder / "run.json").write_text(json.dumps(summary))
    return folder


def _definition(tmp_path: Path, d: dict) -> Path:
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_convergence_epoch_is_the_first_to_reach_90_percent_of_the_gain():
    # first 20, best 340: the target is 20 + 0.9 * 320 = 308, first reached at epoch 30
    assert convergence_epoch([[0, 20.0], [10, 150.0], [20, 300.0], [30, 340.0], [40, 330.0]]) == 30
    assert convergence_epoch([[0, 5.0], [10, 4.0]]) == 0  # never improved: the first evaluation
    assert convergence_epoch([]) is None


def test_comparison_table_mixes_random_dataset_run_and_paper_cells(tmp_path):
    _write_run(tmp_path / "runs/ppmo")
    path = _definition(tmp_path, {
        "kind": "comparison", "title": "mixed", "columns": ["Random", "Ours", "Run", "Paper"], "convergence": True,
        "n_learners": 3, "n_episodes": 2, "seed": 0,
        "rows": [{"label": "2-D cart-pole", "cells": {
            "Random": {"random": "cartpole-2d"},
            "Ours": {"dataset": str(ROOT / "distillhub/data/cartpole-2d-k3")},
            "Run": {"run": "runs/ppmo"},
            "Paper": {"paper": {"mean": 365, "std": 32, "n_learners": 100, "n_episodes": 100}},
        }}, {"label": "quoted only", "cells": {"Paper": {"paper": {"mean": 7.5}}}}],
    })
    long, wide = run_experiment(load_experiment(path))
    cells = wide.loc["2-D cart-pole"]
    assert cells["Run"] == "321.0 ± 12.5" and cells["Paper"] == "365.0 ± 32.0"
    assert wide.loc["quoted only", "Paper"] == "7.5" and wide.loc["quoted only", "Ours"] == "—"
    ours = long[(long["dataset"] == "2-D cart-pole") & (long["distribution"] == "Ours")].iloc[0]
    rand = long[(long["dataset"] == "2-D cart-pole") & (long["distribution"] == "Random")].iloc[0]
    assert ours["n_learners"] == 3 and ours["mean"] > rand["mean"] + 100  # the bundled set learns, random does not
    assert wide.loc["2-D cart-pole (epochs to convergence)", "Run"] == "30"
    assert wide.loc["2-D cart-pole (epochs to convergence)", "Paper"] == ""
    assert "the paper's number, quoted" in set(long["note"])
    md = render(long, wide, "md")
    assert "365.0 ± 32.0" in md and "321.0 ± 12.5" in md


def test_comparison_cell_without_a_source_is_refused(tmp_path):
    path = _definition(tmp_path, {"kind": "comparison", "title": "bad", "columns": ["A"],
                                  "rows": [{"label": "x", "cells": {"A": {"distribution": "lambda"}}}]})
    with pytest.raises(DistillhubError, match="needs one of random, dataset, run, runs, paper"):
        run_experiment(load_experiment(path))


def test_within_checks_count_the_rows_near_the_paper(tmp_path):
    cells = lambda ours, paper: {"Ours": {"paper": {"mean": ours, "std": 1.0}},
                                 "Paper": {"paper": {"mean": paper, "std": 10.0}}}
    path = _definition(tmp_path, {
        "kind": "comparison", "title": "within", "columns": ["Paper", "Ours"],
        "within": [{"column": "Ours", "paper": "Paper"}],
        "rows": [{"label": "near", "cells": cells(115, 100)}, {"label": "far", "cells": cells(125, 100)},
                 {"label": "edge", "cells": cells(80, 100)}, {"label": "ours missing", "cells": {"Paper": {"paper": {"mean": 1}}}}],
    })
    long, wide = run_experiment(load_experiment(path))
    col = "Ours within ±2 std of Paper"
    assert list(wide[col]) == ["yes", "no", "yes", "—", "2 of 3"]
    assert list(wide.index)[-1] == "rows within (count)" and wide.loc["rows within (count)", "Paper"] == ""
    ours = long[long["distribution"] == "Ours"].set_index("dataset")["within_paper"]
    assert ours.to_dict() == {"near": True, "far": False, "edge": True}
    assert "2 of 3" in render(long, wide, "md")
    bad = _definition(tmp_path, {"kind": "comparison", "title": "bad", "columns": ["A"], "within": [{"column": "A", "paper": "B"}],
                                 "rows": [{"label": "x", "cells": {"A": {"paper": {"mean": 1}}}}]})
    with pytest.raises(DistillhubError, match="a `within` check needs `column` and `paper` naming columns"):
        run_experiment(load_experiment(bad))


def test_cost_table_reads_the_runs_clocks(tmp_path):
    _write_run(tmp_path / "a")
    _write_run(tmp_path / "b", algorithm="ppo", seconds_per_epoch=1.25, kshot_seconds_per_learner=None, datapoints=9000)
    path = _definition(tmp_path, {"kind": "cost", "title": "cost", "runs": [{"label": "PPMO", "run": "a"},
                                                                            {"label": "PPO", "run": "b"}]})
    _, wide = run_experiment(load_experiment(path))
    assert list(wide.index) == ["PPMO", "PPO"]
    assert wide.loc["PPO", "seconds per epoch"] == 1.25 and wide.loc["PPO", "datapoints"] == 9000
    assert wide.loc["PPMO", "k-shot training of one learner (s)"] == 0.001
    assert wide.loc["PPO", "k-shot training of one learner (s)"] == ""
    missing = _definition(tmp_path, {"kind": "cost", "title": "cost", "runs": [{"label": "gone", "run": "nowhere"}]})
    with pytest.raises(DistillhubError, match="run summary .* not found"):
        run_experiment(load_experiment(missing))


@pytest.mark.parametrize("name", ["table2", "table3", "table4", "atari_published", "mujoco_fixed_point"])
def test_committed_definitions_load(name):
    exp = load_experiment(ROOT / "eval" / f"{name}.yaml")
    assert exp.kind in ("comparison", "cost")
    if exp.kind == "comparison":
        sources = {k for r in exp.rows for c in r["cells"].values() for k in c if k in ("random", "dataset", "run", "paper")}
        assert sources and all(set(r["cells"]) <= set(exp.columns) for r in exp.rows)


def test_reuse_copies_the_cells_whose_definition_is_saved_and_evaluates_the_rest(tmp_path, capsys):
    """``--reuse``: a second run copies every random and dataset cell of the saved NAME.json (same numbers, no
    evaluation), a changed cell is evaluated again, a row saved before cell keys matches by row, column, size and
    seed, and --reuse on another kind or without saved results is one line, exit code 2."""
    from distillhub.cli import main
    from distillhub.experiments import write_results

    data = str(ROOT / "distillhub/data/cartpole-2d-k3")
    _write_run(tmp_path / "runs/ppmo")
    definition = {"kind": "comparison", "title": "reuse", "columns": ["Random", "Ours", "Run"], "n_learners": 3,
                  "n_episodes": 2, "seed": 0,
                  "rows": [{"label": "cp", "cells": {"Random": {"random": "cartpole-2d"}, "Ours": {"dataset": data},
                                                     "Run": {"run": "runs/ppmo"}}}]}
    path = _definition(tmp_path, definition)
    exp = load_experiment(path)
    first, wide = run_experiment(exp)
    assert first["cell_key"].notna().sum() == 2  # the random and the dataset cell carry their key
    write_results(exp, first, wide, tmp_path / "results")
    saved = tmp_path / "results" / "exp.json"
    again, again_wide = run_experiment(exp, reuse=saved)
    assert again.attrs["reused"] == (2, 2)
    assert list(again["mean"]) == pytest.approx(list(first["mean"]), abs=1e-9)  # the JSON keeps 10 decimals
    assert list(again["seconds"]) == pytest.approx(list(first["seconds"]), abs=1e-3)
    assert all("reused" in n for n in again["note"][again["cell_key"].notna()])
    # results that were themselves reused, reused again: each cell keeps one mark, not one per regeneration
    write_results(exp, again, again_wide, tmp_path / "again")
    twice, _ = run_experiment(exp, reuse=tmp_path / "again" / "exp.json")
    assert twice.attrs["reused"] == (2, 2)
    assert [n.count("reused:") for n in twice["note"][twice["cell_key"].notna()]] == [1, 1]
    # another distribution for the dataset cell: that cell is evaluated again, the random one copied
    definition["rows"][0]["cells"]["Ours"] = {"dataset": data, "distribution": "xe"}
    changed, _ = run_experiment(load_experiment(_definition(tmp_path, definition)), reuse=saved)
    assert changed.attrs["reused"] == (1, 2)
    ours = changed.set_index("distribution").loc["Ours"]
    assert "reused" not in ours["note"] and ours["mean"] != first.set_index("distribution").loc["Ours", "mean"]
    # rows saved before keys were recorded: matched by row, column, size and seed; another seed is not
    rows = json.loads(saved.read_text())
    saved.write_text(json.dumps([{k: v for k, v in r.items() if k != "cell_key"} for r in rows]))
    legacy, _ = run_experiment(exp, reuse=saved)
    assert legacy.attrs["reused"] == (2, 2) and "saved before cell keys" in legacy["note"].iloc[0]
    assert run_experiment(exp, reuse=saved, seed=1)[0].attrs["reused"] == (0, 2)
    # one line and exit code 2: --reuse on another kind, or with no saved results
    table = tmp_path / "random.yaml"
    table.write_text(yaml.safe_dump({"kind": "random-agent", "title": "r", "tasks": ["cartpole-2d"]}))
    path = _definition(tmp_path, definition)
    capsys.readouterr()
    assert main(["table", str(table), "--reuse", "--results-dir", str(tmp_path / "results"), "--no-progress"]) == 2
    assert "--reuse copies cells of a comparison table" in capsys.readouterr().err
    assert main(["table", str(path), "--reuse", "--results-dir", str(tmp_path / "none"), "--no-progress"]) == 2
    assert "run without --reuse once" in capsys.readouterr().err
