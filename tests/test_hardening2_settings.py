"""Issue 37, classes 2 (training side), 3 and 8: every command's settings type is one validator, and the Python
API raises distillhub's own errors.

Property-based (hypothesis): random values for every field of every settings type (``PPMOSettings``,
``PPOSettings``, ``PPOConfig``, ``FidelitySettings``, ``EvalOptions``) are either accepted, and then every field
holds what its rule allows, or refused with one line naming the setting; never a bare Python error. The same
settings reach the CLI (``distill``, ``rl``, ``fidelity`` run in-process through ``distillhub.cli.main`` with the
training itself stubbed out), which refuses them before a folder or an environment exists. The Python API's
public functions get random wrong types and values and answer with ``DistillhubError`` subclasses that are also
the matching built-ins.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import distillhub as dh
from distillhub.cli import main
from distillhub.distill.settings import (
    COMMON_RULES,
    PPMO_RULES,
    PPO_RULES,
    PPMOSettings,
    PPOSettings,
    check_run,
    cpu_cores,
    run_bytes,
)
from distillhub.errors import (
    MAX_MESSAGE_CHARS,
    DistillhubError,
    DistillhubTypeError,
    InvalidArgumentError,
    InvalidSettingsError,
    MemoryLimitError,
)
from distillhub.evaluate.options import EvalOptions
from distillhub.fidelity.ppo import PPO_FIELDS, PPOConfig
from distillhub.fidelity.study import FidelitySettings

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])

# values a hostile user, a YAML file or a script may put in any setting
HOSTILE = st.one_of(
    st.integers(min_value=-3, max_value=5), st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, 1, -1, 0.5, 1e30, -1e-9, 2**64, 2**63]),
    st.booleans(), st.none(), st.text(max_size=8), st.sampled_from(["nan", "1", "lambda", "cpu", "\x1b[31m", ""]),
    st.lists(st.integers(), max_size=2),
)


def _one_line(exc: BaseException) -> None:
    text = str(exc)
    assert "\n" not in text and len(text) <= MAX_MESSAGE_CHARS + 100, text[:300]


def _check_against_rules(obj, rules) -> None:
    """A settings object that was accepted holds, in every ruled field, what the rule allows."""
    for f in dataclasses.fields(obj):
        rule = rules.get(f.name)
        if rule is None:
            continue
        value = getattr(obj, f.name)
        if rule.kind is int:
            assert isinstance(value, int) and not isinstance(value, bool), (f.name, value)
        elif rule.kind is float:
            assert isinstance(value, float) and math.isfinite(value), (f.name, value)
        elif rule.kind is str:
            assert isinstance(value, str), (f.name, value)
            if rule.choices:
                assert value in rule.choices
        if rule.kind in (int, float):
            high = rule.bound()
            assert rule.low is None or value >= rule.low, (f.name, value)
            assert rule.above is None or value > rule.above, (f.name, value)
            assert high is None or value <= high, (f.name, value)


def _settings_strategy(cls, rules):
    """Overrides of a few fields of ``cls``: each a hostile value or the field's own default."""
    names = [f.name for f in dataclasses.fields(cls) if f.name in rules and f.name != "family"]
    return st.dictionaries(st.sampled_from(names), HOSTILE, max_size=4)


@FAST
@given(overrides=_settings_strategy(PPMOSettings, PPMO_RULES))
def test_ppmo_settings_validated_or_refused(overrides):
    try:
        s = PPMOSettings(**overrides)
    except DistillhubError as exc:
        assert isinstance(exc, (ValueError, TypeError))
        _one_line(exc)
        return
    _check_against_rules(s, PPMO_RULES)


@FAST
@given(overrides=_settings_strategy(PPOSettings, PPO_RULES))
def test_ppo_settings_validated_or_refused(overrides):
    try:
        s = PPOSettings(**overrides)
    except DistillhubError as exc:
        _one_line(exc)
        return
    _check_against_rules(s, PPO_RULES)


@FAST
@given(overrides=st.dictionaries(st.sampled_from(list(PPO_FIELDS)), HOSTILE, max_size=4))
def test_fidelity_ppo_config_validated_or_refused(overrides):
    try:
        cfg = PPOConfig(**overrides)
    except DistillhubError as exc:
        _one_line(exc)
        return
    _check_against_rules(cfg, {k: COMMON_RULES[k] for k in PPO_FIELDS})


FIDELITY_FIELDS = [f.name for f in dataclasses.fields(FidelitySettings)]


@FAST
@given(overrides=st.dictionaries(st.sampled_from(FIDELITY_FIELDS), HOSTILE, max_size=4))
def test_fidelity_settings_validated_or_refused(overrides):
    try:
        s = FidelitySettings(**overrides)
    except DistillhubError as exc:
        _one_line(exc)
        return
    for name in ("n_archs", "ppo_steps", "seeds", "gt_episodes", "learners", "episodes", "jobs", "chunk"):
        assert isinstance(getattr(s, name), int) and getattr(s, name) >= 1
    assert 0 <= s.space_seed < 2**64 and 0 <= s.seed < 2**64 and s.jobs <= cpu_cores()


EVAL_FIELDS = [f.name for f in dataclasses.fields(EvalOptions) if f.name not in ("obs_norm", "protocol")]


@FAST
@given(overrides=st.dictionaries(st.sampled_from(EVAL_FIELDS), HOSTILE, max_size=4))
def test_eval_options_validated_or_refused(overrides):
    try:
        opts = EvalOptions(**overrides)
    except DistillhubError as exc:
        assert isinstance(exc, (ValueError, TypeError))
        _one_line(exc)
        return
    for name in ("n_learners", "n_episodes", "max_envs", "warmup_steps"):
        assert type(getattr(opts, name)) is int and 1 <= getattr(opts, name) < 2**63
    assert opts.max_steps is None or 1 <= opts.max_steps <= 10**8
    assert isinstance(opts.random_agent, bool)


@pytest.mark.parametrize("kw, needle", [
    ({"lr": float("nan")}, "--lr"), ({"lr": -1}, "--lr"), ({"n_envs": 0}, "--n-envs"), ({"minibatch": 0}, "--minibatch"),
    ({"threads": 0}, "--threads"), ({"threads": 1000}, "cores"), ({"k": -3}, "--k"), ({"time_budget_s": -1}, "--time"),
    ({"time_budget_s": float("nan")}, "--time-budget-s"), ({"label_lr": -1}, "--label-lr"), ({"gamma": 2}, "--gamma"),
    ({"clip": -1}, "--clip"), ({"eval_every": -1}, "--eval-every"), ({"checkpoint_every_s": -5}, "--checkpoint"),
    ({"inner_lr": 0}, "--inner-lr"), ({"inner_lr": -1}, "--inner-lr"), ({"meta_epochs": -1}, "--meta-epochs"),
    ({"seed": -1}, "--seed"), ({"n_envs": 2.5}, "--n-envs"), ({"lr": "0.1"}, "--lr"), ({"game": "Po\nng"}, "control"),
    ({"encoder_level": 2}, "Atari only"), ({"distribution": "mlp(L=2"}, "never closed"), ({"x_init": "zeros"}, "--x-init"),
])
def test_the_issue_examples_are_refused_naming_the_setting(kw, needle):
    with pytest.raises(DistillhubError) as info:
        PPMOSettings(**kw)
    assert needle in str(info.value) and isinstance(info.value, ValueError)
    _one_line(info.value)


def test_a_wrong_type_is_a_type_error_too():
    with pytest.raises(TypeError):
        PPOSettings(lr="fast")
    with pytest.raises(ValueError):
        PPOSettings(lr="fast")
    with pytest.raises(InvalidSettingsError, match="--epochs"):
        PPOSettings(epochs=-1)
    with pytest.raises(DistillhubError, match="learner spec"):
        PPOSettings(learner="mlp(L=two)")


def test_replace_validates_too():
    s = PPMOSettings()
    with pytest.raises(InvalidSettingsError, match="--n-steps"):
        dataclasses.replace(s, n_steps=0)


# ------------------------------------------------------------------ memory estimate (class 2, training side)
@pytest.mark.parametrize("kw", [{"dims": 1_000_000}, {"k": 1_000_000_000}, {"dims": 1_000_000, "k": 3}])
def test_huge_runs_go_through_the_memory_estimate(kw):
    from distillhub.distill.ppmo import task_of

    s = PPMOSettings(**kw)
    with pytest.raises(MemoryLimitError, match="needs about .* above the limit"):
        check_run(s, task_of(s))


@settings(max_examples=40, deadline=None)
@given(dims=st.integers(1, 10**7), k=st.integers(0, 10**10), n_envs=st.integers(1, 10**6),
       limit=st.sampled_from(["64MB", "1G", "100G"]))
def test_run_refused_exactly_when_its_estimate_is_above_the_limit(dims, k, n_envs, limit):
    from distillhub.distill.ppmo import task_of
    from distillhub.limits import MAX_K, memory_limit_of, parse_size

    s = PPMOSettings(dims=dims, k=k, n_envs=n_envs)
    task = task_of(s)
    need = run_bytes(s, task)
    with memory_limit_of(limit):
        if need > parse_size(limit):
            with pytest.raises(MemoryLimitError):
                check_run(s, task)
        elif (k or task.k_min) > MAX_K:
            with pytest.raises(InvalidSettingsError, match="instances a dataset may hold"):
                check_run(s, task)
        else:
            check_run(s, task)


def test_the_default_runs_fit_a_small_machine():
    """The estimate must not refuse what the families run by default (a 2 GB limit: a small CI machine)."""
    from distillhub.distill.ppmo import task_of
    from distillhub.distill.settings import family_defaults
    from distillhub.limits import memory_limit_of

    with memory_limit_of("2G"):
        for family, extra in (("cartpole", {}), ("gym", {"env": "Acrobot-v1"})):
            for cls in (PPMOSettings, PPOSettings):
                s = cls(**{**family_defaults(cls, family), "family": family, **extra})
                check_run(s, task_of(s))


# ------------------------------------------------------------------ the CLI refuses before any work
class _Accepted(Exception):
    """Raised by the stubbed run: the command validated everything and would start training now."""


@pytest.fixture
def stub_runs(monkeypatch):
    from distillhub.distill import ppmo, ppo
    from distillhub.fidelity import study

    def accepted(*args, **kwargs):
        raise _Accepted

    monkeypatch.setattr(ppmo, "PPMORun", accepted)
    monkeypatch.setattr(ppo, "PPORun", accepted)
    monkeypatch.setattr(study, "run_fidelity", accepted)


def _cli(argv: list[str], capsys) -> tuple[int | str, str]:
    try:
        rc: int | str = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    except _Accepted:
        rc = "accepted"
    return rc, capsys.readouterr().err


FLAG_VALUES = st.one_of(st.sampled_from(["0", "-1", "1", "2", "nan", "inf", "-inf", "1e30", "2.5", "x", "", "1000",
                                         "18446744073709551616", "0.99", "1e-9"]),
                        st.integers(-5, 10**6).map(str))
DISTILL_FLAGS = ["--lr", "--n-envs", "--minibatch", "--threads", "--k", "--time-budget-s", "--label-lr", "--gamma",
                 "--clip", "--eval-every", "--checkpoint-every-s", "--inner-lr", "--meta-epochs", "--seed", "--n-steps",
                 "--policy-epochs", "--gae-lambda", "--ent-coef", "--max-grad-norm", "--final-learners", "--dims",
                 "--inner-lr-min", "--eval-learners", "--checkpoint-every"]
RL_FLAGS = [f for f in DISTILL_FLAGS if f not in ("--k", "--label-lr", "--inner-lr", "--meta-epochs", "--inner-lr-min")]
RL_FLAGS += ["--epochs"]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=st.sampled_from(["distill", "rl"]), flags=st.data())
def test_cli_settings_validated_or_refused_before_any_folder(command, flags, stub_runs, tmp_path, capsys):
    names = DISTILL_FLAGS if command == "distill" else RL_FLAGS
    chosen = flags.draw(st.dictionaries(st.sampled_from(names), FLAG_VALUES, min_size=1, max_size=3))
    out = tmp_path / f"run-{abs(hash(tuple(chosen.items())))}"
    argv = [command, "cartpole", "--out", str(out), "--no-progress"]
    for flag, value in chosen.items():
        argv += [f"{flag}={value}"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DISTILLHUB_MEMORY_LIMIT", "4G")
        rc, err = _cli(argv, capsys)
    assert not out.exists(), "a refused (or stubbed) run created its folder"
    if rc == "accepted":
        return
    assert rc == 2, (argv, err)
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith(f"distillhub {command}"), err


@pytest.mark.parametrize("argv, needle", [
    (["distill", "cartpole", "--lr", "nan"], "--lr"),
    (["distill", "cartpole", "--n-envs", "0"], "--n-envs"),
    (["distill", "cartpole", "--k", "-3"], "--k"),
    (["rl", "cartpole", "--threads", "1000"], "--threads"),
    (["distill", "cartpole", "--gamma", "2"], "--gamma"),
    (["distill", "cartpole", "--dims", "1000000"], "memory"),
    (["distill", "cartpole", "--k", "1000000000"], "memory"),
    (["distill", "cartpole", "--seeds", "0..100000"], "more than 1000 runs"),
    (["distill", "cartpole", "--seeds", "0..1", "--ray-address", "bogus://x:1"], "no Ray address"),
    (["rl", "cartpole", "--epochs", "-1"], "--epochs"),
    (["fidelity", "cartpole-2d-k3", "--space-seed", "-1"], "--space-seed"),
    (["fidelity", "cartpole-2d-k3", "--jobs", "100000"], "--jobs"),
    (["fidelity", "cartpole-2d-k3", "--lr", "nan"], "--lr"),
    (["eval", "cartpole-2d-k3", "--max-steps", str(10**30)], "--max-steps"),
])
def test_cli_issue_examples_one_line_exit_2(argv, needle, stub_runs, tmp_path, capsys):
    out = tmp_path / "out"
    extra = ["--out", str(out)] if argv[0] in ("distill", "rl", "fidelity") else []
    rc, err = _cli([*argv, *extra, "--no-progress"], capsys)
    assert rc == 2 and err.count("\n") == 1 and needle in err, err
    assert not out.exists()


def test_cli_ray_address_refused_without_importing_ray(tmp_path, capsys):
    """`--ray-address bogus://x:1` is refused by its form, before Ray is imported (its traceback never shows)."""
    import sys

    had_ray = "ray" in sys.modules
    rc, err = _cli(["distill", "cartpole", "--seeds", "0..1", "--ray-address", "bogus://x:1", "--out",
                    str(tmp_path / "r")], capsys)
    assert rc == 2 and err.count("\n") == 1 and "no Ray address" in err, err
    assert had_ray or "ray" not in sys.modules


@settings(max_examples=80, deadline=None)
@given(text=st.one_of(st.text(max_size=40), st.from_regex(r"(ray://)?[a-z0-9.:\[\]/-]{0,30}(:[0-9]{0,6})?",
                                                          fullmatch=True)))
def test_ray_address_accepted_or_refused_by_its_form(text):
    from distillhub.executors import check_ray_address

    try:
        assert check_ray_address(text) == text
    except DistillhubError as exc:
        assert isinstance(exc, ValueError)
        _one_line(exc)


@settings(max_examples=80, deadline=None)
@given(text=st.one_of(st.from_regex(r"[0-9]{1,25}(\.\.[0-9]{1,25})?(,[0-9]{1,7}(\.\.[0-9]{1,7})?){0,3}",
                                    fullmatch=True), st.text(max_size=20)))
def test_seeds_bounded_before_the_list_is_built(text):
    from distillhub.distill.multirun import MAX_RUNS, parse_seeds

    try:
        seeds = parse_seeds(text)
    except DistillhubError as exc:
        _one_line(exc)
        return
    assert 1 <= len(seeds) <= MAX_RUNS and all(s >= 0 for s in seeds)


# ------------------------------------------------------------------ class 8: the Python API
NOT_A_COUNT = st.one_of(st.integers(max_value=0), st.integers(min_value=2**63), st.floats(), st.booleans(),
                        st.text(max_size=3), st.lists(st.integers(), max_size=1))


@pytest.fixture(scope="module")
def ds():
    return dh.load("cartpole-2d-k3")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(field=st.sampled_from(["n_learners", "n_episodes", "max_envs", "max_steps", "seed", "warmup_steps"]),
       value=NOT_A_COUNT)
def test_api_evaluate_refuses_bad_counts_with_its_own_errors(ds, field, value):
    if field == "seed" and isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**64:
        return  # a valid seed
    for call in (lambda: dh.evaluate(ds, **{field: value}), lambda: dh.evaluate_grid(ds, "h=8", **{field: value})):
        with pytest.raises(DistillhubError) as info:
            call()
        assert isinstance(info.value, (ValueError, TypeError))
        _one_line(info.value)


WRONG_TYPES = st.sampled_from([3, 2.5, None, b"x", {"a": 1}, object(), [3], True])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=WRONG_TYPES, which=st.sampled_from(["datasets", "distributions", "executor", "grid", "act",
                                                 "paper_rows", "options", "unknown"]))
def test_api_evaluate_refuses_wrong_types(ds, value, which):
    calls = {
        "datasets": lambda: dh.evaluate(value),
        "distributions": lambda: dh.evaluate(ds, value if not isinstance(value, list) else [value]),
        "executor": lambda: dh.evaluate(ds, executor=value if value is not None else 3),
        "grid": lambda: dh.evaluate_grid(ds, value),
        "act": lambda: dh.evaluate_grid(ds, "h=8", act=value),
        "paper_rows": lambda: dh.evaluate_grid(ds, "h=8", paper_rows=value if value is not True else 1),
        "options": lambda: dh.evaluate(ds, options=value if value is not None else 3),
        "unknown": lambda: dh.evaluate(ds, n_lerners=value),
    }
    with pytest.raises(DistillhubError) as info:
        calls[which]()
    # a mapping is a grid's type, so a grid mapping with no axis L or h is a bad value, not a bad type
    assert isinstance(info.value, ValueError if which == "grid" and isinstance(value, dict) else TypeError)
    _one_line(info.value)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(models=st.sampled_from([3, "mlp", None, {"a": torch.nn.Linear(8, 4)}, 2.5]),
       inplace=st.sampled_from([False, 1, "yes", None]))
def test_api_train_refuses_wrong_types(ds, models, inplace):
    with pytest.raises(DistillhubError) as info:
        dh.train(models, ds, inplace=inplace)
    assert isinstance(info.value, (TypeError, ValueError))
    _one_line(info.value)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=st.sampled_from(["episodes", "seed", "names", "models", "device", "names-count"]), value=NOT_A_COUNT)
def test_api_score_refuses_bad_arguments(ds, case, value):
    model = torch.nn.Linear(8, 4)
    calls = {
        "episodes": lambda: dh.score(model, ds, episodes=value),
        "seed": lambda: dh.score(model, ds, episodes=2, seed=value if not (isinstance(value, int) and value >= 0)
                                 else -1),
        "names": lambda: dh.score(model, ds, episodes=2, names=value if not isinstance(value, (list, str)) else [3]),
        "models": lambda: dh.score(value if not isinstance(value, list) else 3, ds, episodes=2),
        "device": lambda: dh.score(model, ds, episodes=2, device="bogus"),
        "names-count": lambda: dh.score([model, model], ds, episodes=2, names=["one"]),
    }
    with pytest.raises(DistillhubError) as info:
        calls[case]()
    assert isinstance(info.value, (TypeError, ValueError))
    _one_line(info.value)


@settings(max_examples=60, deadline=None)
@given(name=st.one_of(st.text(max_size=30), st.sampled_from([3, None, b"lambda", ["lambda"], "", " ", "space:",
                                                             "mlp(", "mlp(L=2", "\ufefflambda"])))
def test_api_get_distribution_returns_or_refuses(name):
    try:
        dist = dh.get_distribution(name)
    except DistillhubError as exc:
        assert isinstance(exc, (TypeError, ValueError))
        _one_line(exc)
        return
    assert dist.sample(2, torch.Generator().manual_seed(0))


@pytest.mark.parametrize("kwargs, cls", [
    ({"path": 3}, TypeError), ({"path": ""}, ValueError), ({"path": "x.pt", "k": -1}, ValueError),
    ({"path": "x.pt", "k": 2.5}, ValueError), ({"path": "x.pt", "task": 3}, TypeError),
    ({"path": "x.pt", "name": "a\x1bb"}, ValueError), ({"path": "x.pt", "name": 3}, TypeError),
    ({"path": "x.pt", "source_url": "https://x\n"}, ValueError), ({"path": "x.pt", "encoder": 5}, TypeError),
])
def test_api_import_legacy_checks_its_arguments_first(kwargs, cls):
    with pytest.raises(DistillhubError) as info:
        dh.import_legacy(**kwargs)
    assert isinstance(info.value, cls)
    _one_line(info.value)


@pytest.mark.parametrize("call", [
    lambda: dh.fidelity(3), lambda: dh.fidelity("cartpole-2d-k3", settings=3),
    lambda: dh.fidelity("cartpole-2d-k3", ppo={"lr": 1}), lambda: dh.fidelity("cartpole-2d-k3", n_arch=3),
    lambda: dh.fidelity("cartpole-2d-k3", n_archs=-1), lambda: dh.fidelity("cartpole-2d-k3", space_seed=-1),
    lambda: dh.LearnerSpec.parse(3), lambda: dh.LearnerSpec.from_dict([1]), lambda: dh.LearnerSpec(out_gain=True),
    lambda: dh.load(b"cartpole-2d-k3"), lambda: dh.EvalOptions.of(3),
])
def test_api_public_names_raise_their_own_errors(call):
    with pytest.raises(DistillhubError) as info:
        call()
    assert isinstance(info.value, (TypeError, ValueError))
    _one_line(info.value)


def test_error_types_subclass_the_builtins():
    from distillhub.errors import (
        DistillhubValueError,
        InvalidArgumentTypeError,
        InvalidSettingsTypeError,
        InvalidSpecError,
        UnknownNameError,
    )

    assert issubclass(DistillhubTypeError, TypeError) and issubclass(DistillhubValueError, ValueError)
    for cls in (InvalidArgumentError, InvalidSettingsError, InvalidSpecError, UnknownNameError):
        assert issubclass(cls, DistillhubValueError)
    for cls in (InvalidArgumentTypeError, InvalidSettingsTypeError):
        assert issubclass(cls, TypeError) and issubclass(cls, ValueError) and issubclass(cls, DistillhubError)
    assert InvalidArgumentTypeError("x", argument="n").argument == "n"


def test_score_charges_no_start_up_to_the_first_model(ds, monkeypatch):
    """The environment is warmed up once, before any model's clock starts."""
    from distillhub import api

    events: list[str] = []
    real = api._warm_up
    monkeypatch.setattr(api, "_warm_up", lambda *a: (events.append("warm-up"), real(*a)))
    from distillhub.evaluate import rollout

    run = rollout.run_episodes
    monkeypatch.setattr(rollout, "run_episodes", lambda *a, **k: (events.append("play"), run(*a, **k))[1])
    table = dh.score([torch.nn.Linear(8, 4), torch.nn.Linear(8, 4)], ds, episodes=2)
    assert events[0] == "warm-up" and events.count("warm-up") == 1 and len(table) == 2


def test_env_var_ray_address_checked_too(monkeypatch):
    from distillhub.executors import get_executor

    monkeypatch.setenv("RAY_ADDRESS", "bogus://x:1")
    with pytest.raises(InvalidArgumentError, match="RAY_ADDRESS"):
        get_executor("ray")


def test_no_settings_module_imports_torch_at_import():
    import subprocess
    import sys

    code = "import sys, distillhub.distill.settings, distillhub.evaluate.options; assert 'torch' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code], timeout=60, check=False,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}).returncode == 0
