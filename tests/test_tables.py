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
    with pytest.raises(DistillhubError, match="needs one of random, dataset, card, run, runs, paper"):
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


def _copy_card(tmp_path: Path, results: list | None) -> Path:
    """The bundled cartpole-2d-k3 copied with ``results`` on its card (None: no results)."""
    import shutil

    from distillhub.artifact import CARD_FILE
    from distillhub.card import parse_card, render_card

    folder = tmp_path / "set"
    shutil.copytree(ROOT / "distillhub/data/cartpole-2d-k3", folder)
    card = parse_card((folder / CARD_FILE).read_text(encoding="utf-8"))
    if results is None:
        card.meta.pop("results", None)
    else:
        card.meta["results"] = results
    (folder / CARD_FILE).write_text(render_card(card), encoding="utf-8")
    return folder


def test_a_card_cell_takes_the_cards_result_without_evaluating(tmp_path, monkeypatch):
    """``card: REF``: the card's recorded result (its lambda row) is the cell, copied with what the card says of
    the measurement, and nothing is evaluated; ``details`` show its size and the set's meta-epochs and time; a
    card with no result is one line naming the fix."""
    import distillhub.experiments.run as run_module

    row = {"distribution": "lambda", "n_learners": 32, "n_episodes": 2, "seed": 100, "mean": 349.4531, "std": 86.1361,
           "iqm": 352.1875, "ci_low": 321.1719, "ci_high": 380.8036, "seconds": 78.8, "protocol": "v2",
           "selection_seed": 1234}
    folder = _copy_card(tmp_path, [{**row, "distribution": "xe", "mean": 1.0}, row])
    _write_run(tmp_path / "runs/made-it", selected_meta_epoch=30, seconds=600.0)
    path = _definition(tmp_path, {
        "kind": "comparison", "title": "card", "columns": ["Card", "Card (paper)"], "convergence": True,
        "details": ["size", "epochs", "time"],
        "rows": [{"label": "cp", "cells": {"Card": {"card": str(folder), "run": "runs/made-it"}}}]})
    real = run_module.run_cells
    monkeypatch.setattr(run_module, "run_cells", lambda work, *a, **k: real(work, *a, **k) if not work else pytest.fail(
        "a card cell was evaluated"))
    long, wide = run_experiment(load_experiment(path))
    cell = long.iloc[0]
    assert (cell["mean"], cell["std"], cell["seed"], cell["n_learners"], cell["n_episodes"]) == (349.4531, 86.1361, 100, 32, 2)
    assert cell["selection_seed"] == 1234 and cell["source"] == "cartpole-2d-k3"
    assert "evaluation seed 100" in cell["note"] and "selected at seed 1234" in cell["note"]
    from distillhub.registry import load_dataset

    prov = load_dataset(folder).card.meta["provenance"]  # the set's meta-epochs and training time: the card's
    epochs = (f"meta-epoch {prov['selected_meta_epoch']:,} of {prov['meta_epochs']:,}"
              if prov["selected_meta_epoch"] != prov["meta_epochs"] else f"{prov['meta_epochs']:,} meta-epochs")
    assert wide.loc["cp", "Card"] == f"349.5 ± 86.1 (32 x 2; {epochs}; {prov['wall_time_s'] / 60:.0f} min)"
    assert wide.loc["cp", "Card (paper)"] == "—"  # a declared column with no cell is shown, empty
    assert wide.loc["cp (epochs to convergence)", "Card"] == "30"  # from the run's curve
    bare = _copy_card(tmp_path / "bare", None)
    path = _definition(tmp_path, {"kind": "comparison", "title": "card", "columns": ["Card"],
                                  "rows": [{"label": "cp", "cells": {"Card": {"card": str(bare)}}}]})
    with pytest.raises(DistillhubError, match="records no result; evaluate it with `{dataset: "):
        run_experiment(load_experiment(path))


def test_details_show_size_epochs_and_time_and_are_checked(tmp_path):
    _write_run(tmp_path / "runs/snap", selected_meta_epoch=30, seconds=600.0)
    _write_run(tmp_path / "runs/last", algorithm="ppo", epochs=1500, seconds=5400.0)
    path = _definition(tmp_path, {
        "kind": "comparison", "title": "details", "columns": ["Snap", "Last", "Paper"], "details": ["size", "epochs", "time"],
        "rows": [{"label": "r", "cells": {"Snap": {"run": "runs/snap"}, "Last": {"run": "runs/last"},
                                          "Paper": {"paper": {"mean": 2123}}}}]})
    long, wide = run_experiment(load_experiment(path))
    assert wide.loc["r", "Snap"] == "321.0 ± 12.5 (10 x 2; meta-epoch 30 of 40; 10 min)"
    assert wide.loc["r", "Last"] == "321.0 ± 12.5 (10 x 2; 1,500 epochs; 90 min)"
    assert wide.loc["r", "Paper"] == "2123.0"  # no size, no epochs: nothing added
    assert set(long["source"].dropna()) == {"runs/snap", "runs/last"}
    bad = _definition(tmp_path, {"kind": "comparison", "title": "bad", "columns": ["A"], "details": ["seeds"],
                                 "rows": [{"label": "x", "cells": {"A": {"paper": {"mean": 1}}}}]})
    with pytest.raises(DistillhubError, match="`details` takes size, epochs, time, got 'seeds'"):
        load_experiment(bad)


@pytest.mark.parametrize("name", ["table2", "table2_runs", "table3", "table4", "atari_published", "mujoco_fixed_point"])
def test_committed_definitions_load(name):
    exp = load_experiment(ROOT / "eval" / f"{name}.yaml")
    assert exp.kind in ("comparison", "cost")
    if exp.kind == "comparison":
        kinds = ("random", "dataset", "card", "run", "runs", "paper")
        sources = {k for r in exp.rows for c in r["cells"].values() for k in c if k in kinds}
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
