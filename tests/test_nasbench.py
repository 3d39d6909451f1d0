"""The tabular NAS benchmark (distillhub.fidelity.nasbench) and ``distillhub nasbench``: hand-made benchmarks whose
right answers are known, the folder's round trip and its checks, determinism of the replays, one-line errors, and
one tiny study built and replayed end to end."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from distillhub.artifact import sha256_file
from distillhub.card import parse_card
from distillhub.cli import main
from distillhub.errors import ChecksumError, DatasetNotFoundError, InvalidArgumentError, InvalidDatasetError
from distillhub.fidelity.nasbench import (
    BENCHMARK_FILE,
    Halving,
    ReplaySettings,
    TabularBenchmark,
    load_benchmark,
    replay,
)
from distillhub.fidelity.nasbench.strategies import Ledger
from distillhub.learners.space import load_space

pytest.importorskip("optuna")


def synthetic(n: int = 12, seeds: int = 3, rollouts: int = 27, *, noise: float = 0.0, seed: int = 0) -> TabularBenchmark:
    """A benchmark whose truth is known: returns 10, 20, ..., 10 n in a shuffled order, every seed alike unless
    ``noise``, learning curves rising linearly to the truth (so every rung ranks as the truth does), a perfect
    proxy, its reverse, a noisy one (``one_step``) and the parameter count; the random agent at 0."""
    rng = np.random.default_rng(seed)
    truth = rng.permutation(np.arange(1, n + 1) * 10.0)
    scores = truth[:, None] + noise * rng.standard_normal((n, seeds))
    curves = truth[:, None, None] * np.linspace(0.1, 1.0, rollouts)[None, None, :] + np.zeros((n, seeds, 1))
    curves[:, :, 0] = np.nan  # no episode ended in the first rollout: read as the random agent's return
    space = load_space("mlp")
    return TabularBenchmark(
        specs=[str(s) for s in space.sample(n, 0)], n_params=np.arange(n) * 100 + 10, scores=scores, curves=curves,
        env_steps=np.arange(1, rollouts + 1) * 64, seconds=np.full((n, seeds), 2.0),
        proxies={"perfect": truth.copy(), "reverse": -truth, "n_params": np.arange(n, dtype=float),
                 "one_step": truth + 40.0 * rng.standard_normal(n)},
        random_agent=0.0, task="cartpole-2d", space=space.to_dict(), study="synthetic", seeds=list(range(seeds)),
        ppo={"n_envs": 2, "n_steps": 32}, name="synthetic", study_seconds={"one_step": 6.0})


# ------------------------------------------------------------------ known answers
def test_a_perfect_proxy_finds_the_best_with_one_run():
    bench = synthetic()
    res = replay(bench, ["screen"], proxy="perfect", replays=3, top_m=(1,))
    for t in res.of("screen"):
        assert t.rollouts[0] == bench.n_rollouts and t.regret[0] == 0.0  # compute 1.0, regret 0
        assert t.regret_at(1.0)[0] == 0.0 and np.isinf(t.regret_at(0.99)[0])  # nothing before the first run
        assert t.proxy_queries == bench.n_archs
    assert res.top_m()["regret_median"].tolist() == [0.0]
    worst = replay(bench, ["screen"], proxy="reverse", replays=1).of("screen")[0]
    assert worst.regret[0] == pytest.approx(100 * (120 - 10) / 120) and worst.compute_to(5.0) == bench.n_archs


def test_the_auc_objective_judges_by_the_area_under_the_learning_curve():
    """`--objective auc`: the best architecture is the one that learns fastest, not the one that ends highest. Here
    the final returns are the truth of `synthetic` but every curve jumps from 1 to 100 at a rollout set by the reverse
    order of the final returns, so the lowest final return has the largest area."""
    bench = synthetic(n=6, rollouts=12)
    order = np.argsort(np.argsort(-bench.scores[:, 0]))  # 0 for the best final return
    for a in range(bench.n_archs):
        jump = 1 + 2 * (bench.n_archs - 1 - order[a])  # the best final return jumps last
        bench.curves[a, :, :] = np.where(np.arange(12) >= jump, 100.0, 1.0)
    auc = bench.for_objective("auc")
    assert auc.objective == "auc" and bench.for_objective("return") is bench
    assert auc.best() != bench.best() and auc.best() == int(np.argmin(bench.scores[:, 0]))
    by_area = replay(bench, ["screen"], proxy="perfect", replays=1, top_m=(1,), objective="auc").of("screen")[0]
    assert by_area.regret[0] > 0  # the proxy ranks by final return: its favourite is not the fastest learner
    assert replay(bench, ["random"], replays=1, objective="auc").of("random")[0].regret[-1] == 0.0
    with pytest.raises(Exception, match="objective"):
        bench.for_objective("speed")


def test_random_search_regret_never_rises_and_spends_n_runs():
    bench = synthetic()
    for t in replay(bench, ["random"], replays=5).of("random"):
        assert (np.diff(t.regret) <= 0).all() and t.regret[-1] == 0.0
        assert t.total == bench.n_archs and (t.rollouts % bench.n_rollouts == 0).all()


@pytest.mark.parametrize("kind", ["sha", "asha", "hyperband"])
def test_successive_halving_spends_less_than_n_full_runs(kind):
    bench = synthetic()
    for t in replay(bench, [kind], replays=3).of(kind):
        assert t.total < bench.n_archs  # pruned trials stop early
        assert t.regret[-1] == 0.0  # rungs rank as the truth does: the best is never pruned


def test_a_pruned_trial_counts_the_rollouts_it_used():
    """Two architectures, eta 2, first rung after 1 rollout: the worse one, second in line, is pruned after its
    first rollout (compute 1/E); first in line it runs to the end and the better one is never pruned."""
    bench = synthetic(n=2, seeds=1, rollouts=8)
    bench.curves[:, :, 0] = bench.true_mean()[:, None]  # a first rollout that ranks them
    good, E = bench.best(), bench.n_rollouts
    totals = set()
    for k in range(12):
        ledger = Ledger(bench, np.zeros(2, dtype=np.int64), bench.filled_curves())
        Halving("asha", eta=2, min_rollouts=1).run(bench, ledger, np.random.default_rng(k))
        t = ledger.trajectory("asha", k)
        first = int(t.arch[0])
        assert ledger.rollouts == (E + 1 if first == good else 2 * E)
        totals.add(ledger.rollouts)
    assert totals == {E + 1, 2 * E}  # both orders came up


def test_regret_is_undefined_when_nothing_beats_the_random_agent():
    bench = synthetic()
    bench.random_agent = 1000.0
    with pytest.raises(ValueError, match="no architecture beats the random agent"):
        replay(bench, ["random"], replays=1)


# ------------------------------------------------------------------ the folder
def test_save_load_round_trip(tmp_path):
    bench = synthetic(noise=3.0)
    folder = bench.save(tmp_path / "bench")
    meta = parse_card((folder / "README.md").read_text(), validate=False).meta
    assert meta["sha256"] == sha256_file(folder / BENCHMARK_FILE)
    assert {k: meta[k] for k in ("name", "task", "space", "n_archs", "seeds", "ppo_steps", "study", "license")} == {
        "name": "synthetic", "task": "cartpole-2d", "space": "mlp", "n_archs": 12, "seeds": 3, "ppo_steps": 27 * 64,
        "study": "synthetic", "license": "mit"}
    again = load_benchmark(folder)
    assert again.specs == bench.specs and again.seeds == bench.seeds and again.ppo == bench.ppo
    for key in ("scores", "curves", "env_steps", "seconds", "n_params"):
        np.testing.assert_array_equal(getattr(again, key), getattr(bench, key))  # NaN where no episode ended too
    assert again.proxies.keys() == bench.proxies.keys() and all(
        np.array_equal(again.proxies[k], bench.proxies[k]) for k in bench.proxies)
    assert again.random_agent == 0.0 and again.study_seconds == {"one_step": 6.0} and again.space == bench.space
    settings = {"replays": 2, "proxy": "perfect"}
    a, b = replay(bench, ["random", "screen"], **settings), replay(again, ["random", "screen"], **settings)
    assert a.trajectories_frame().equals(b.trajectories_frame())


def test_a_corrupt_or_foreign_folder_is_refused(tmp_path):
    folder = synthetic().save(tmp_path / "bench")
    data = bytearray((folder / BENCHMARK_FILE).read_bytes())
    data[-5] ^= 0xFF
    (folder / BENCHMARK_FILE).write_bytes(bytes(data))
    with pytest.raises(ChecksumError, match="does not match the card"):
        load_benchmark(folder)
    with pytest.raises(DatasetNotFoundError, match="no benchmark folder"):
        load_benchmark(tmp_path / "nothing")
    card = tmp_path / "dataset"
    card.mkdir()
    (card / BENCHMARK_FILE).write_bytes(b"")
    (card / "README.md").write_text("---\nname: x\nsha256: abc\n---\n")
    with pytest.raises(InvalidDatasetError, match="kind: nasbench"):
        load_benchmark(card)
    # a file whose sha256 matches its card but whose arrays disagree with each other
    bad = synthetic()
    bad.save(tmp_path / "shapes")
    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    path = tmp_path / "shapes" / BENCHMARK_FILE
    with safe_open(str(path), framework="np") as f:
        header = f.metadata()
    arrays = load_file(str(path))
    arrays["curves"] = arrays["curves"][:, :, :5]
    save_file(arrays, str(path), metadata=header)
    readme = tmp_path / "shapes" / "README.md"
    text = readme.read_text()
    readme.write_text(text.replace(parse_card(text, validate=False).meta["sha256"], sha256_file(path)))
    with pytest.raises(InvalidDatasetError, match="`curves` has shape"):
        load_benchmark(tmp_path / "shapes")


# ------------------------------------------------------------------ determinism and settings
def test_replays_are_deterministic():
    bench = synthetic(noise=15.0)
    names = ["random", "asha", "hyperband", "sha", "screen", "tpe"]
    one = replay(bench, names, replays=3, seed=7, proxy="n_params", queries=6)
    two = replay(bench, names, replays=3, seed=7, proxy="n_params", queries=6)
    assert one.trajectories_frame().equals(two.trajectories_frame())
    assert one.table().equals(two.table()) and one.markdown() == two.markdown()
    other = replay(bench, ["random"], replays=3, seed=8)
    first = [t.arch.tolist() for t in one.of("random")]
    assert first != [t.arch.tolist() for t in other.of("random")]  # another seed, another order
    assert len({tuple(a) for a in first}) > 1  # and each replay its own


@pytest.mark.parametrize("overrides, needle", [
    ({"top_m": (0,)}, "between 1 and"), ({"top_m": (13,)}, "between 1 and"), ({"replays": 0}, "replays"),
    ({"proxy": "onestep"}, "unknown proxy"), ({"eta": 1}, "eta"), ({"min_rollouts": 28}, "first rung"),
])
def test_bad_settings_are_one_line(overrides, needle):
    with pytest.raises((InvalidArgumentError, ValueError), match=needle):
        replay(synthetic(), ["screen"], **overrides)
    with pytest.raises(ValueError, match="unknown strategy `foo`"):
        replay(synthetic(), ["random", "foo"])


def test_outputs(tmp_path):
    res = replay(synthetic(noise=5.0), ["random", "asha", "screen"], ReplaySettings(replays=3, proxy="perfect",
                                                                                    top_m=(1, 3)))
    paths = res.write(tmp_path / "out" / "replay")
    assert sorted(p.name for p in paths) == ["replay-reach.csv", "replay-top-m.csv", "replay-trajectories.csv",
                                             "replay.csv", "replay.md", "replay.png"]
    md = (tmp_path / "out" / "replay.md").read_text()
    assert "regret (%) = 100 x (best true mean return" in md and "PPO compute to reach regret <= 5%" in md
    reach = res.reach().set_index("strategy")
    assert reach.loc["screen", "compute_to_target_median"] == 1.0 and reach.loc["random", "replays_reaching"] == 3
    assert np.isnan(reach.loc["screen", "proxy_seconds"])  # `perfect` has no recorded seconds
    assert "seconds not recorded" in reach.loc["screen", "proxy_compute"] and reach.loc["random", "proxy_compute"] == "none"
    one = replay(synthetic(), ["screen"], replays=1).reach().iloc[0]  # the study recorded one_step's 6 s
    assert one.proxy_seconds == 6.0 and "about 3 PPO runs' seconds" in one.proxy_compute


def test_a_combination_costs_the_scores_it_combines():
    """The small-step proxy costs its own cells; its combination with synflow both; parameter counts nothing."""
    from distillhub.fidelity.nasbench.table import proxy_cost

    bench = dataclasses.replace(synthetic(), study_seconds={"one_step": 6.0, "small_step": 5.0, "synflow": 0.5})
    assert proxy_cost(bench, "small_step") == 5.0 and proxy_cost(bench, "combo_zero") == 5.5
    assert proxy_cost(bench, "combo_rank") == 6.0 and proxy_cost(bench, "n_params") == 0.0
    assert proxy_cost(bench, "lr_calibrated") is None  # its own cells were not timed here


# ------------------------------------------------------------------ the command line
def _refused(argv, capsys) -> str:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    return err


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    folder = synthetic().save(tmp_path / "bench")
    cases = [(["--strategies", "random,foo"], "unknown strategy"), (["--proxy", "onestep"], "did you mean `one_step`"),
             (["--top-m", "0"], "between 1 and"), (["--top-m", "13"], "between 1 and"),
             (["--replays", "0"], "positive integer"), (["--top-m", "x"], "comma-separated")]
    for args, needle in cases:
        assert needle in _refused(["nasbench", "replay", str(folder), *args], capsys)
    assert "no benchmark folder" in _refused(["nasbench", "replay", str(tmp_path / "none")], capsys)
    (folder / BENCHMARK_FILE).write_bytes(b"not a benchmark")
    assert "sha256" in _refused(["nasbench", "replay", str(folder)], capsys)
    study = tmp_path / "study.yaml"
    study.write_text("kind: fidelity\ntitle: t\ndatasets: [{source: cartpole-2d-k3}]\nfidelity: {n_archs: 3}\n")
    assert "run `distillhub table" in _refused(["nasbench", "build", str(study), "-o", str(tmp_path / "b")], capsys)


def test_a_tiny_study_built_and_replayed(tmp_path, monkeypatch, capsys):
    """A real study (4 architectures x 2 seeds of 2,048 PPO steps), saved as `distillhub table` saves it, built into a
    benchmark from its cached ground truth, replayed from the command line; with the cache gone, the build refuses."""
    from distillhub.experiments import load_experiment, run_experiment, write_results

    monkeypatch.setenv("DISTILLHUB_CACHE", str(tmp_path / "cache"))
    study = tmp_path / "tiny.yaml"
    study.write_text(
        "kind: fidelity\ntitle: tiny\ndatasets: [{source: cartpole-2d-k3}]\n"
        "fidelity: {space: mlp, n_archs: 4, ppo_steps: 2000, seeds: 2, gt_episodes: 2, learners: 2, episodes: 1,\n"
        "  bootstrap: 20, lr_grid: [1, 4], k_steps: 2, horizon: 0,\n"
        "  ppo: {n_envs: 2, n_steps: 32, minibatch: 32, policy_epochs: 2}}\n")
    exp = load_experiment(study)
    long, wide = run_experiment(exp)
    write_results(exp, long, wide, exp.results_dir)
    archs = long.attrs["archs"]

    assert main(["nasbench", "build", str(study), "-o", str(tmp_path / "bench")]) == 0
    bench = load_benchmark(tmp_path / "bench")
    assert bench.n_archs == 4 and bench.n_seeds == 2 and bench.n_rollouts == 32 and bench.ppo_steps == 2048
    assert bench.specs == archs["spec"].tolist() and bench.study == str(study)
    np.testing.assert_allclose(bench.true_mean(), archs["gt_mean"].to_numpy())
    np.testing.assert_array_equal(bench.proxy("one_step"), archs["one_step"].to_numpy())
    assert {"one_step", "lr_calibrated", "k_step", "n_params", "synflow"} <= set(bench.proxies)
    assert bench.study_seconds["one_step"] > 0 and np.isfinite(bench.random_agent)
    capsys.readouterr()

    prefix = tmp_path / "out" / "replay"
    assert main(["nasbench", "replay", str(tmp_path / "bench"), "--replays", "3", "--top-m", "1,2",
                 "--strategies", "random,asha,screen,tpe", "-o", str(prefix)]) == 0
    out = capsys.readouterr().out
    assert "## PPO compute to reach regret <= 5%" in out and "| screen" in out
    assert len(prefix.with_name("replay-reach.csv").read_text().splitlines()) == 5  # a header, a row per strategy
    assert all(prefix.with_name(f"replay{s}").is_file() for s in (".md", ".csv", "-top-m.csv", "-trajectories.csv",
                                                                  ".png"))

    monkeypatch.setenv("DISTILLHUB_CACHE", str(tmp_path / "empty"))
    assert "are not in the cache" in _refused(["nasbench", "build", str(study), "-o", str(tmp_path / "b2")], capsys)
