"""Bad MuJoCo inputs get one clear line: statistics of the wrong length, NaN/Inf or negative
statistics, and a dataset scored in another version of its environment (``-v5`` on ``-v4``)."""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor

import pytest
import torch
from safetensors.torch import save_file

from distillhub.card import parse_card, render_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset
from distillhub.errors import DistillhubError, InvalidDatasetError, UnknownNameError
from distillhub.evaluate.core import evaluate
from distillhub.evaluate.play import scoring_task
from distillhub.families.mujoco import MUJOCO_V4, MUJOCO_V5, mujoco_task
from distillhub.tasks import parse_task, task_for_env, task_from_dict

try:
    from clitools import run_cli
except ImportError:  # run from the project root as a package
    from tests.clitools import run_cli

FAST = ["--agents", "2", "--episodes", "1", "--max-steps", "5", "--no-progress"]


def make_dataset(env: str = "Hopper", version: str = "v4", *, stats: bool = True, **extras) -> Dataset:
    task = mujoco_task(env, version)
    g = torch.Generator().manual_seed(0)
    if stats:
        extras = {"obs_mean": torch.zeros(task.obs_dim), "obs_var": torch.ones(task.obs_dim), **extras}
    return Dataset.from_tensors(
        torch.randn(4, task.obs_dim, generator=g), torch.randn(4, task.n_actions, generator=g), 0.1, task,
        name=f"test/{task.name}", provenance={"kind": "test"}, extras={"y_logstd": torch.zeros(1, task.n_actions), **extras},
    )


def save_with(ds: Dataset, folder, **tensors):
    """Save ``ds``, then overwrite some tensors (keeping the card's sha256 right), bypassing validation."""
    ds.save(folder)
    save_file({**ds.tensors(), **tensors}, str(folder / TENSORS_FILE))
    card = parse_card((folder / CARD_FILE).read_text(), validate=False)
    card.meta["sha256"] = hashlib.sha256((folder / TENSORS_FILE).read_bytes()).hexdigest()
    (folder / CARD_FILE).write_text(render_card(card))
    return folder


def nan(n: int) -> torch.Tensor:
    return torch.full((n,), float("nan"))


# ---------------------------------------------------------------- tasks

def test_v5_sizes_differ_from_v4_where_gymnasium_says_so():
    assert MUJOCO_V5 == {
        "Ant": (105, 8), "HalfCheetah": (17, 6), "Hopper": (11, 3), "Humanoid": (348, 17), "HumanoidStandup": (348, 17),
        "InvertedDoublePendulum": (9, 1), "Reacher": (10, 2), "Walker2d": (17, 6),
    }
    for env in MUJOCO_V4:
        for version in ("v4", "v5"):
            task = mujoco_task(env, version)
            assert task_from_dict(task.to_dict()) == task
            assert task.label == f"{env}-{version}"
        assert mujoco_task(env, "v5").name == f"{env.lower()}-v5" and parse_task(f"{env.lower()}-v5").env_id == f"{env}-v5"
        assert parse_task(env.lower()) == mujoco_task(env)  # the published -v4 datasets keep the short name


@pytest.mark.parametrize("env", sorted(MUJOCO_V4))
@pytest.mark.parametrize("version", ["v4", "v5"])
def test_sizes_match_gymnasium(env, version):
    pytest.importorskip("mujoco")
    import warnings

    import gymnasium as gym

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        e = gym.make(f"{env}-{version}")
    task = mujoco_task(env, version)
    assert (e.observation_space.shape, e.action_space.shape) == (task.obs_shape, (task.n_actions,))
    e.close()


def test_unknown_versions_and_envs():
    with pytest.raises(InvalidDatasetError, match="Hopper-v3 is not supported: distillhub knows Hopper-v4 and Hopper-v5"):
        task_for_env("Hopper-v3")
    with pytest.raises(UnknownNameError, match="did you mean `Hopper-v5`"):
        task_for_env("Hoper-v5")
    card = make_dataset().card.meta["task"]
    with pytest.raises(InvalidDatasetError, match="Hopper-v2 is not supported"):
        task_from_dict({**card, "env_id": "Hopper-v2"})


# ---------------------------------------------------------------- statistics

def test_valid_v5_artifact_round_trips(tmp_path):
    ds = make_dataset("Ant", "v5")
    back = Dataset.load(ds.save(tmp_path / "ant-v5"))
    assert back.task == mujoco_task("Ant", "v5") and back.card.meta["task"]["env_id"] == "Ant-v5"
    assert back.extras["obs_mean"].shape == (105,) and back.x.shape == (4, 105)


def test_statistics_of_the_wrong_length():
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(obs_mean=torch.zeros(17))
    assert str(info.value) == "dataset `test/hopper`: `obs_mean` has 17 values but Hopper-v4 observes 11"
    assert info.value.field == "obs_mean"
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(obs_var=torch.ones(12))
    assert str(info.value) == "dataset `test/hopper`: `obs_var` has 12 values but Hopper-v4 observes 11"
    assert info.value.field == "obs_var"
    with pytest.raises(InvalidDatasetError) as info:  # an Ant-v5 normaliser on an Ant-v4 card
        make_dataset("Ant", obs_mean=torch.zeros(105), obs_var=torch.ones(105))
    assert str(info.value) == (
        "dataset `test/ant`: `obs_mean` has 105 values but Ant-v4 observes 27 "
        "(105 is what Ant-v5 observes: a dataset distilled there says task.env_id Ant-v5)"
    )


@pytest.mark.parametrize(("extras", "field", "message"), [
    ({"obs_mean": nan(11)}, "obs_mean",
     "tensor `obs_mean` contains NaN values (11 of 11); observation statistics must be finite"),
    ({"obs_var": torch.tensor([1.0] * 10 + [float("inf")])}, "obs_var",
     "tensor `obs_var` contains Inf values (1 of 11); observation statistics must be finite"),
    ({"obs_var": torch.tensor([1.0] * 3 + [-0.5] + [1.0] * 7)}, "obs_var",
     "`obs_var` has 1 negative value(s) (first -0.5 at index 3); variances must be >= 0"),
])
def test_bad_statistics_are_rejected(extras, field, message):
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(**extras)
    assert str(info.value) == f"dataset `test/hopper`: {message}" and info.value.field == field


# ---------------------------------------------------------------- scoring in another environment

def test_env_override_in_the_library():
    v5 = make_dataset(version="v5")
    assert scoring_task(v5) is v5.task and scoring_task(v5, "Hopper-v5") is v5.task
    assert scoring_task(v5, "hopper-v5") is v5.task
    with pytest.raises(DistillhubError, match="distilled on Hopper-v5; Hopper-v4 is another version"):
        evaluate(v5, n_learners=2, n_episodes=1, env="Hopper-v4")
    with pytest.raises(DistillhubError, match="Ant-v4 observes 27 values where Ant-v5 observes 105"):
        scoring_task(make_dataset("Ant", "v5"), "Ant-v4")
    with pytest.raises(DistillhubError, match="Walker2d-v4 is a different task"):
        scoring_task(v5, "Walker2d-v4")
    from distillhub.api import evaluate_df

    with pytest.raises(DistillhubError, match="Hopper-v4 is another version"):
        evaluate_df(v5, n_learners=2, n_episodes=1, env="Hopper-v4")


# ---------------------------------------------------------------- the CLI

V5_ON_V4 = (
    "dataset `test/hopper-v5` was distilled on Hopper-v5; Hopper-v4 is another version of that environment "
    "(gymnasium changed rewards, dynamics or observations between -v4 and -v5; both observe 11 values), so the "
    "dataset's learners cannot be scored there: drop --env or distil a dataset on Hopper-v4"
)
OTHER_TASK = (
    "dataset `test/hopper-v5` was distilled on Hopper-v5 (11 observed values, 3 actions); Walker2d-v5 is a different "
    "task (17 observed values, 6 actions), so the dataset's learners cannot be scored there: drop --env or evaluate "
    "a dataset made for Walker2d-v5"
)
FINITE = "; observation statistics must be finite"
# case -> (folder, extra arguments, the error line after `distillhub eval: error: `)
CLI_CASES = {
    "mean-17": ("mean-17", [], "dataset `test/hopper`: `obs_mean` has 17 values but Hopper-v4 observes 11"),
    "mean-nan": ("mean-nan", [], f"dataset `test/hopper`: tensor `obs_mean` contains NaN values (11 of 11){FINITE}"),
    "var-inf": ("var-inf", [], f"dataset `test/hopper`: tensor `obs_var` contains Inf values (11 of 11){FINITE}"),
    "var-neg": ("var-neg", [],
                "dataset `test/hopper`: `obs_var` has 11 negative value(s) (first -1 at index 0); variances must be >= 0"),
    "v5-on-v4": ("hopper-v5", ["--env", "Hopper-v4"], V5_ON_V4),
    "other-task": ("hopper-v5", ["--env", "Walker2d-v5"], OTHER_TASK),
    "unknown-env": ("hopper-v5", ["--env", "Hoper-v4"], "unknown environment `Hoper-v4` (did you mean `Hopper-v4`?)"),
}


def _write_artifacts(d):
    hopper4 = make_dataset()
    make_dataset(version="v5").save(d / "hopper-v5")
    save_with(hopper4, d / "mean-17", obs_mean=torch.zeros(17))
    save_with(hopper4, d / "mean-nan", obs_mean=nan(11))
    save_with(hopper4, d / "var-inf", obs_var=torch.full((11,), float("inf")))
    save_with(hopper4, d / "var-neg", obs_var=-torch.ones(11))


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory):
    d = tmp_path_factory.mktemp("mujoco-inputs")
    _write_artifacts(d)
    return d


def _check_one_line(rc: int, stderr: str, case: str) -> None:
    expected = CLI_CASES[case][2]
    assert rc == 2, stderr[-2000:]
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    if case == "unknown-env":
        assert lines[0].startswith(f"distillhub eval: error: {expected}; known: Acrobot-v1, Ant-v4, Ant-v5, ")
    else:
        assert lines[0] == f"distillhub eval: error: {expected}"


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_one_line(artifacts, case, capsys, monkeypatch):
    """Through the CLI's own entry point, in-process (a torch import per case would cost seconds)."""
    from distillhub.cli import main

    monkeypatch.delenv("DISTILLHUB_DEBUG", raising=False)
    folder, extra, _ = CLI_CASES[case]
    rc = main(["eval", str(artifacts / folder), *extra, *FAST])
    captured = capsys.readouterr()
    assert captured.out == ""
    _check_one_line(rc, captured.err, case)


def test_cli_real_processes(artifacts, tmp_path):
    """As genuine ``python -m distillhub`` processes: a -v5 dataset refused on -v4, and run on its own -v5."""
    pytest.importorskip("mujoco")
    folder = artifacts / "hopper-v5"
    with ThreadPoolExecutor(max_workers=2) as pool:
        refused = pool.submit(run_cli, "eval", str(folder), "--env", "Hopper-v4", *FAST, check=False)
        runs = pool.submit(run_cli, "eval", str(folder), "--env", "Hopper-v5", *FAST, "--format", "csv", check=False)
        refused, runs = refused.result(), runs.result()
    _check_one_line(refused.returncode, refused.stderr, "v5-on-v4")
    assert runs.returncode == 0, runs.stderr[-2000:]
    header, row = runs.stdout.strip().splitlines()[:2]
    assert header.startswith("dataset,distribution,n_learners,n_episodes")
    assert row.startswith("test/hopper-v5,lambda,2,1,")


def test_cli_help_explains_env(capsys):
    from distillhub.cli import main

    with pytest.raises(SystemExit) as info:
        main(["eval", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--env ENV_ID" in text and "the environment to score in" in text and "Hopper-v5 dataset on Hopper-v4" in text
