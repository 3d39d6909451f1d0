"""The committed Table 2 (``eval/table2.yaml``): the paper's shape (one row per game, the random agent, RL and
l = 4..0, the paper's number beside each of ours), its bundled cells following their cards' unseen-seed results
without the emulator, and the record of every experiment row in ``eval/table2_runs.yaml``."""

import json
from pathlib import Path

import pytest

from distillhub.experiments import load_experiment, run_experiment

ROOT = Path(__file__).resolve().parents[1]
EVAL = ROOT / "eval"
GAMES = ["Space Invaders", "Centipede", "Pong"]
OURS = ["RL", "l = 4", "l = 3", "l = 2", "l = 1", "l = 0 (full)"]
BUNDLED = {"Space Invaders": "spaceinvaders-k10-l4", "Centipede": "centipede-k10-l4"}
# every run folder that eval/table2.yaml's rows named before they moved to eval/table2_runs.yaml
FORMER_RUNS = [
    "atari-pong-k4", "atari-pong-k4-l1", "atari-pong-k4-l2", "atari-pong-k4-l3", "atari-pong-k4-l4", "atari-ppo-pong",
    "centipede-k10-l4", "centipede-k10-l4-ent0", "centipede-k10-l4-llr2e-2", "centipede-k10-l4-lr3",
    "centipede-k10-l4-raw", "centipede-k10-l4-raw-s1", "centipede-k10-l4-zeros", "pong-k10-l4", "ppo-centipede",
    "ppo-pong", "ppo-spaceinvaders", "spaceinvaders-k10-l3-ladder-ent1", "spaceinvaders-k10-l3-spread",
    "spaceinvaders-k10-l3-spread-s1", "spaceinvaders-k10-l4-ent3e-3", "spaceinvaders-k10-l4-lr3",
    "spaceinvaders-k10-l4-lr3-play", "spaceinvaders-k10-l4-raw", "spaceinvaders-k10-l4-spread",
    "spaceinvaders-k10-l4-spread-ent1", "spaceinvaders-k10-l4-spread-ent1-s1", "spaceinvaders-k10-l4-spread-ent1-s2",
    "spaceinvaders-k10-l4-spread-eps8", "spaceinvaders-k4-l4",
]


def _card_result(name: str) -> dict:
    """The lambda result on the bundled card, read from its file (the number the table must show)."""
    from distillhub.artifact import CARD_FILE
    from distillhub.card import parse_card
    from distillhub.references import recorded_result

    card = parse_card((ROOT / "distillhub/data" / name / CARD_FILE).read_text(encoding="utf-8"))
    result = recorded_result(card.meta)
    assert result is not None, name
    return result


def test_table2_has_the_papers_shape():
    exp = load_experiment(EVAL / "table2.yaml")
    assert exp.kind == "comparison" and [r["label"] for r in exp.rows] == GAMES
    assert exp.columns[0] == "Random"
    assert [c for c in exp.columns[1:] if not c.endswith("(paper)")] == OURS
    for ours in OURS:  # the paper's column right beside each of ours
        i = exp.columns.index(ours)
        assert exp.columns[i + 1] == f"{ours.split(' (')[0]} (paper)"
    assert set(exp.details) == {"size", "epochs", "time"} and exp.convergence
    quoted = {(r["label"], c): cell["paper"]["mean"] for r in exp.rows for c, cell in r["cells"].items() if "paper" in cell}
    assert quoted == {("Space Invaders", "l = 4 (paper)"): 2123, ("Pong", "l = 4 (paper)"): 21.0,
                      ("Centipede", "l = 2 (paper)"): 8266, ("Centipede", "l = 0 (paper)"): 8042}
    for game, name in BUNDLED.items():  # the bundled set is its level's cell, read from its card
        cell = next(r for r in exp.rows if r["label"] == game)["cells"]["l = 4"]
        assert cell["card"] == f"distillhub/{name}" and (EVAL / cell["run"] / "run.json").is_file()
    notes = " ".join(exp.notes)
    assert "eval/table2_runs.yaml" in notes and "docs/experiments.md" in notes
    assert "below 350" in notes


def test_table2_runs_keeps_every_former_row():
    runs = load_experiment(EVAL / "table2_runs.yaml")
    named = {c["run"].removeprefix("distillation/") for r in runs.rows for c in r["cells"].values() if "run" in c}
    assert set(FORMER_RUNS) <= named and len(runs.rows) >= 21
    assert len(runs.notes) >= 13  # the experiments' notes moved with their rows
    table2 = load_experiment(EVAL / "table2.yaml")  # every run Table 2 shows is a row of the record
    shown = {c["run"].removeprefix("distillation/") for r in table2.rows for c in r["cells"].values() if "run" in c}
    assert shown <= named


def test_table2_regenerates_from_cards_and_runs_without_the_emulator(monkeypatch):
    """``--reuse``: the random-agent cells come from the saved JSON, the card and run cells from their files, so
    nothing is evaluated; each bundled cell is its card's result, on a seed that did not select it, >= 64 episodes."""
    import distillhub.experiments.run as run_module

    saved = EVAL / "results" / "table2.json"
    real = run_module.run_cells
    monkeypatch.setattr(run_module, "run_cells", lambda work, *a, **k: real(work, *a, **k) if not work else pytest.fail(
        f"Table 2 evaluated {len(work)} cell(s); the saved random-agent cells should be reused"))
    long, wide = run_experiment(load_experiment(EVAL / "table2.yaml"), reuse=saved)
    assert list(wide.index[:3]) == GAMES and all(i.endswith("(epochs to convergence)") for i in wide.index[3:])
    assert list(wide.columns) == load_experiment(EVAL / "table2.yaml").columns
    for game, name in BUNDLED.items():
        result = _card_result(name)
        cell = long[(long["dataset"] == game) & (long["distribution"] == "l = 4")].iloc[0]
        assert cell["mean"] == pytest.approx(result["mean"]) and cell["std"] == pytest.approx(result["std"])
        assert (cell["seed"], cell["n_learners"], cell["n_episodes"]) == (result["seed"], result["n_learners"],
                                                                          result["n_episodes"])
        assert wide.loc[game, "l = 4"].startswith(f"{result['mean']:.1f} ± {result['std']:.1f} "
                                                  f"({result['n_learners']} x {result['n_episodes']}; ")
        assert result["n_learners"] * result["n_episodes"] >= 64, f"{name}: its card's result is not re-measured"
        assert result.get("selection_seed") is not None and result["seed"] != result["selection_seed"]
    assert wide.loc["Space Invaders", "l = 4 (paper)"] == "2123.0" and wide.loc["Pong", "RL (paper)"] == "—"
    assert "(16 x 1; " in wide.loc["Space Invaders", "l = 3"]  # a run folder's cell says it is 16 episodes


def test_committed_table2_results_follow_the_cards():
    """The saved eval/results/table2.json shows each bundled card's current result: a card re-measured since
    asks for `distillhub table eval/table2.yaml --reuse`."""
    rows = json.loads((EVAL / "results" / "table2.json").read_text(encoding="utf-8"))
    cells = {(r["dataset"], r["distribution"]): r for r in rows}
    assert {r["dataset"] for r in rows} == set(GAMES)
    for game, name in BUNDLED.items():
        saved, result = cells[(game, "l = 4")], _card_result(name)
        assert (saved["mean"], saved["seed"], saved["n_learners"] * saved["n_episodes"]) == pytest.approx(
            (result["mean"], result["seed"], result["n_learners"] * result["n_episodes"])), (
            f"{name}'s card changed: run `distillhub table eval/table2.yaml --reuse`")
