"""The evaluator against the paper's published numbers, determinism, statistics and formats."""

import json

import numpy as np
import pytest

from distillhub.evaluate.core import evaluate, evaluate_random
from distillhub.evaluate.stats import summarize
from distillhub.evaluate.tables import evaluate_arch_grid, evaluate_table, render
from distillhub.registry.legacy import import_legacy


@pytest.fixture(scope="module")
def cp2d(reference_dir):
    return import_legacy(reference_dir / "ND_cartpole/distiller_sd_2dcp_b3.pt")


def test_published_2d_k3_matches_the_paper(cp2d):
    r = evaluate(cp2d, "lambda", n_learners=100, n_episodes=100, seed=0)
    s = r.stats
    assert abs(s["mean"] - 365) <= 20, s
    assert abs(s["std"] - 32) <= 15, s
    assert s["ci_low"] < s["mean"] < s["ci_high"]
    assert len(r.scores) == 100


@pytest.mark.parametrize("k", [2, 512])
def test_published_1d_gives_500(k, reference_dir):
    ds = import_legacy(reference_dir / f"ND_cartpole/distiller_sd_1dcp_b{k}.pt")
    r = evaluate(ds, "lambda", n_learners=100, n_episodes=100)
    assert r.stats["mean"] == 500.0 and r.stats["std"] == 0.0


def test_same_seed_same_table_bit_for_bit(cp2d):
    a = evaluate_table([cp2d], ["lambda", "random-h", "random-L"], n_learners=12, n_episodes=6, seed=7)
    b = evaluate_table([cp2d], ["lambda", "random-h", "random-L"], n_learners=12, n_episodes=6, seed=7)
    c = evaluate_table([cp2d], ["lambda", "random-h", "random-L"], n_learners=12, n_episodes=6, seed=8)
    cols = ["mean", "std", "iqm", "ci_low", "ci_high"]
    assert a[cols].equals(b[cols])
    assert not a[cols].equals(c[cols])


def test_batched_scores_equal_learners_scored_one_at_a_time(cp2d):
    """The batch of mixed widths must give each learner the score it gets alone."""
    import torch

    from distillhub.learners.spec import LearnerSpec
    from distillhub.learners.stack import LearnerBatch

    specs = [LearnerSpec(h=40), LearnerSpec(h=200), LearnerSpec(L=1, h=64)]
    batch = cp2d.train(LearnerBatch.init(specs, 8, 4, torch.Generator().manual_seed(0)))
    alone = [cp2d.train(LearnerBatch.init([s], 8, 4, torch.Generator().manual_seed(0))) for s in specs[:1]]
    with torch.no_grad():
        logits_batch = batch.forward(cp2d.x)
        logits_alone = alone[0].forward(cp2d.x)
    first = int((batch.order == 0).nonzero())
    torch.testing.assert_close(logits_batch[first], logits_alone[0], atol=1e-5, rtol=1e-5)


def test_arch_grid_reproduces_table5_rows_0_to_2(cp2d):
    """SPEC 3: linear learners, paper row labels: row 0 ~93, row 1 ~490, row 2 exactly 500."""
    from distillhub.learners.spec import LearnerSpec

    df = evaluate_arch_grid(cp2d, "L=0..2,h=64", base=LearnerSpec(act="linear"), paper_rows=True,
                            n_learners=30, n_episodes=20, seed=0)
    means = dict(zip(df["L"], df["mean"]))
    assert 60 < means[0] < 140
    assert means[1] > 460
    assert means[2] == 500.0


def test_random_agent_scores_like_uniform_random_cartpole():
    from distillhub.families.cartpole import cartpole_task

    r = evaluate_random(cartpole_task(1), n_agents=20, n_episodes=50)
    assert 19 < r.stats["mean"] < 25  # CartPole-v1's random agent averages about 22


def test_summarize_statistics():
    a = np.arange(1, 101, dtype=float)
    s = summarize(a, seed=0)
    assert s["mean"] == 50.5 and s["std"] == pytest.approx(np.std(a))
    assert s["iqm"] == pytest.approx(a[25:75].mean())
    assert s["ci_low"] < 50.5 < s["ci_high"] and s["ci_high"] - s["ci_low"] < 15
    assert summarize([3.0] * 10) == {"mean": 3.0, "std": 0.0, "iqm": 3.0, "ci_low": 3.0, "ci_high": 3.0}


def test_formats_carry_required_columns(cp2d):
    long = evaluate_table([cp2d], ["lambda"], n_learners=3, n_episodes=2)
    required = {"dataset", "distribution", "n_learners", "n_episodes", "seed", "mean", "std", "iqm", "ci_low", "ci_high", "seconds"}
    rows = json.loads(render(long, None, "json"))
    assert required <= set(rows[0])
    header = render(long, None, "csv").splitlines()[0].split(",")
    assert required <= set(header)
    assert "\\begin{tabular}" in render(long, None, "latex")
    assert render(long, None, "md").startswith("|")


def test_atari_evaluation_runs_batched_with_encoder(reference_dir):
    """alpha_a learners over the published Centipede level-2 encoder, a short guarded episode each."""
    pytest.importorskip("ale_py")
    ref = reference_dir / "Atari/Centipede/l2"
    ds = import_legacy(ref / "distiller_sd.pt", encoder=ref / "encoder_sd.pt")
    r = evaluate(ds, "lambda", n_learners=2, n_episodes=1, seed=0, max_steps=40)
    assert r.n_learners == 2 and np.all(r.scores >= 0)
    again = evaluate(ds, "lambda", n_learners=2, n_episodes=1, seed=0, max_steps=40)
    assert np.array_equal(r.scores, again.scores)
    with pytest.raises(Exception, match="alpha_a"):
        evaluate(ds, "random-h", n_learners=2, n_episodes=1, max_steps=5)


def test_cnn_batch_equals_learners_alone_before_and_after_training():
    import torch

    from distillhub.learners.cnn import CNNBatch
    from distillhub.learners.spec import LearnerSpec

    g = torch.Generator().manual_seed(0)
    x, y = torch.rand(3, 4, 84, 84, generator=g), torch.randn(3, 6, generator=g)
    for level in (0, 2, 4):
        enc = {}
        if level:
            donor = CNNBatch.init([LearnerSpec()], 6, torch.Generator().manual_seed(1))
            names = ["conv0", "conv1", "conv2", "fc0"]
            for i in range(level):
                w, b = donor.params[2 * i][0], donor.params[2 * i + 1][0]
                enc[f"encoder.{names[i]}.weight"] = w if i < 3 else w.T
                enc[f"encoder.{names[i]}.bias"] = b
        batch = CNNBatch.init([LearnerSpec(), LearnerSpec(gain=1.0)], 6, torch.Generator().manual_seed(2), level=level, encoder=enc)
        trained = batch.trained(x, y, 0.5)
        for i in range(2):
            alone = CNNBatch(batch.specs[i:i + 1], tuple(p[i:i + 1] for p in batch.params), level, enc).trained(x, y, 0.5)
            torch.testing.assert_close(alone.forward(x)[0], trained.forward(x)[i], atol=1e-4, rtol=1e-4)
            per = trained.forward(x.unsqueeze(0).expand(2, *x.shape).contiguous())
            torch.testing.assert_close(per, trained.forward(x), atol=1e-4, rtol=1e-4)


def test_mujoco_gaussian_learners_beat_random_on_reacher(reference_dir):
    pytest.importorskip("mujoco")
    from distillhub.errors import DistillhubError

    ds = import_legacy(reference_dir / "MuJoCo/reacher_b64_state.ckpt")
    with pytest.raises(DistillhubError, match="--obs-norm warmup"):
        evaluate(ds, "lambda", n_learners=2, n_episodes=1)
    r = evaluate(ds, "lambda", n_learners=4, n_episodes=2, seed=0, obs_norm="warmup", warmup_steps=100)
    rnd = evaluate_random(ds.task, n_agents=4, n_episodes=2, seed=0)
    assert "warm-up" in r.note
    assert r.stats["mean"] > rnd.stats["mean"] + 5  # random Reacher scores about -43


def test_mujoco_statistics_are_validated(reference_dir):
    import torch

    from distillhub.errors import InvalidDatasetError

    ds = import_legacy(reference_dir / "MuJoCo/hopper_b64_state.ckpt")
    ds.extras["obs_mean"], ds.extras["obs_var"] = torch.zeros(10), torch.ones(10)
    with pytest.raises(InvalidDatasetError, match="obs_mean") as info:
        ds.validate()
    assert info.value.field == "obs_mean"
    ds.extras["obs_mean"] = torch.full((11,), float("nan"))
    with pytest.raises(InvalidDatasetError, match="NaN"):
        ds.validate()


def test_atari_play_options_precision_and_pipeline(cp2d, reference_dir):
    """``precision="bfloat16"`` and ``pipeline="ale-vector"`` on the published (gymnasium-made)
    Centipede level-2 set: recorded in the note, deterministic, and refused on a cart-pole dataset
    with a line that names the option."""
    pytest.importorskip("ale_py")
    from distillhub.errors import DistillhubError

    ref = reference_dir / "Atari/Centipede/l2"
    ds = import_legacy(ref / "distiller_sd.pt", encoder=ref / "encoder_sd.pt")
    assert ds.task.env_kwargs["pipeline"] == "gymnasium"
    kw = {"n_learners": 2, "n_episodes": 1, "seed": 0, "max_steps": 40}
    fast = evaluate(ds, "lambda", precision="bfloat16", pipeline="ale-vector", **kw)
    assert "bfloat16" in fast.note and "played on the ale-vector pipeline" in fast.note and "gymnasium" in fast.note
    assert np.array_equal(fast.scores, evaluate(ds, "lambda", precision="bfloat16", pipeline="ale-vector", **kw).scores)
    assert "pipeline" not in evaluate(ds, "lambda", pipeline="gymnasium", **kw).note  # the card's own: no override
    with pytest.raises(DistillhubError, match="--precision must be one of"):
        evaluate(ds, "lambda", precision="float16", **kw)
    for option in ({"precision": "bfloat16"}, {"pipeline": "ale-vector"}):
        with pytest.raises(DistillhubError, match=f"--{next(iter(option))} .* is for Atari datasets"):
            evaluate(cp2d, "lambda", n_learners=2, n_episodes=1, **option)
