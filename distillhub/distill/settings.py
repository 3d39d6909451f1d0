"""Settings of distillation and RL runs: one dataclass each, a docstring per field, CLI-parsable, and validated.

Every field has a :class:`Rule` (its type, its range, its choices), checked when the settings are made, so the
CLI's flags, the Python API (``PPMOSettings(lr=float("nan"))``) and a YAML definition meet the same rules, and a
bad value is refused in one line naming the setting before any environment starts or any folder is made.
:func:`check_run` adds what needs the task: the run's memory estimate (``--dims 1000000``, ``--k 1000000000``)
against the memory limit, before anything is allocated. The fidelity study's settings
(:class:`~distillhub.fidelity.study.FidelitySettings`, :class:`~distillhub.fidelity.ppo.PPOConfig`) use the
same rules (:func:`check_fields`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from itertools import pairwise
from typing import TYPE_CHECKING, Any, get_type_hints

from distillhub.errors import InvalidSettingsError, InvalidSettingsTypeError, strip_control
from distillhub.evaluate.options import MAX_EPISODE_STEPS

if TYPE_CHECKING:
    from distillhub.tasks import Task

__all__ = [
    "PPMOSettings",
    "PPOSettings",
    "Rule",
    "add_settings_arguments",
    "check_fields",
    "check_run",
    "cpu_cores",
    "family_defaults",
    "field_defaults",
    "run_bytes",
    "settings_from_args",
]

MAX_INT = 2**63 - 1
"""Largest integer any count may be (torch's int64): beyond it a count is no count."""


def cpu_cores() -> int:
    """The CPU cores this process may run on (its affinity where the platform says, else the machine's)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Rule:
    """What one setting may hold: ``kind`` (int, float, str or bool); for a number its range (``low`` and
    ``high`` inclusive, ``above`` strictly greater; ``high`` may be a function, such as the machine's cores);
    for a string its ``choices`` (none: any string without control characters, empty unless ``required``).
    ``note`` says what a special value means (``0: no limit``)."""

    kind: type
    low: float | None = None
    high: float | Callable[[], float] | None = None
    above: float | None = None
    choices: tuple[str, ...] = ()
    required: bool = False
    note: str = ""

    def bound(self) -> float | None:
        return self.high() if callable(self.high) else self.high

    def describe(self) -> str:
        """``an integer from 1 to 2``, ``a finite number > 0``, ``one of normal, states``."""
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return f"one of {', '.join(self.choices)}" if self.choices else "a name" if self.required else "a string"
        what = "an integer" if self.kind is int else "a finite number"
        high, low = _num(self.bound()), _num(self.low)
        if self.above is not None:
            what += f" > {_num(self.above)}"
            return what + (f" and <= {high}" if high is not None else "")
        if low is not None and high is not None:
            return what + f" from {low} to {high}"
        if low is not None:
            return what + f" >= {low}"
        return what + (f" <= {high}" if high is not None else "")

    def check(self, flag: str, value: Any) -> Any:
        """``value`` as the setting holds it (an int from a numpy integer, a float from an int), or
        :class:`InvalidSettingsError` naming ``flag``, what it must be and what it got."""
        given = value
        ok, value = _coerce(self.kind, value)
        if ok and self.kind in (int, float):
            high = self.bound()
            ok = ((self.low is None or value >= self.low) and (self.above is None or value > self.above)
                  and (high is None or value <= high) and (self.kind is float or abs(value) <= MAX_INT))
        elif ok and self.kind is str:
            ok = (value in self.choices if self.choices else not (self.required and not value.strip())) and (
                strip_control(value) == value)
        if not ok:
            note = f" ({self.note})" if self.note else ""
            shown = repr(given) if not isinstance(given, str) or strip_control(given) == given else (
                f"{given!r}, which holds control characters")
            wrong_type = not _coerce(self.kind, given)[0] and not (self.kind is float and _is_number(given))
            cls = InvalidSettingsTypeError if wrong_type else InvalidSettingsError
            huge = (" (and at most 2**63 - 1)" if self.kind is int and not wrong_type and abs(value) > MAX_INT
                    and self.bound() is None else "")
            raise cls(f"{flag} must be {self.describe()}{note}{huge}, got {shown}")
        return value


def _num(x: float | None) -> str | None:
    """A bound as a message shows it: ``1``, ``0.5``, ``18446744073709551615``."""
    if x is None:
        return None
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _is_number(value: Any) -> bool:
    """A real number of any kind (NaN and infinities included), not a bool or a string."""
    if isinstance(value, (bool, str, bytes)):
        return False
    if isinstance(value, int):
        return True
    try:
        float(value)
    except (TypeError, ValueError, OverflowError):
        return False
    return True


def _coerce(kind: type, value: Any) -> tuple[bool, Any]:
    if kind is bool:
        return isinstance(value, bool), value
    if kind is str:
        return isinstance(value, str), value
    if isinstance(value, (bool, str, bytes)):
        return False, value
    if kind is int:
        if isinstance(value, int):
            return True, value
        if hasattr(value, "__index__"):  # numpy and torch integers
            try:
                return True, int(value.__index__())
            except TypeError:
                return False, value
        return False, value
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        return False, value
    return math.isfinite(number), number if math.isfinite(number) else value


def check_fields(settings: Any, rules: Mapping[str, Rule], *, flag: Callable[[str], str] | None = None) -> None:
    """Check (and normalise in place) every field of the dataclass ``settings`` that ``rules`` has a rule for;
    ``flag(name)`` is how a message names a field (default ``--name-with-dashes``, as the CLI's flag)."""
    name_of = flag or (lambda name: "--" + name.replace("_", "-"))
    for f in fields(settings):
        rule = rules.get(f.name)
        if rule is None:
            continue
        value = rule.check(name_of(f.name), getattr(settings, f.name))
        if value is not getattr(settings, f.name):
            object.__setattr__(settings, f.name, value)  # (frozen dataclasses too)


def _count(low: int = 1, **kw: Any) -> Rule:
    return Rule(int, low=low, **kw)


def _positive(**kw: Any) -> Rule:
    return Rule(float, above=0, **kw)


COMMON_RULES: dict[str, Rule] = {
    "family": Rule(str, required=True), "dims": _count(), "game": Rule(str, required=True),
    "env": Rule(str, required=True), "seed": Rule(int, low=0, high=2**64 - 1),
    "n_envs": _count(), "n_steps": _count(), "policy_epochs": _count(), "minibatch": _count(),
    "gamma": Rule(float, low=0, high=1), "gae_lambda": Rule(float, low=0, high=1), "clip": _positive(),
    "ent_coef": Rule(float, low=0), "vf_coef": Rule(float, low=0), "max_grad_norm": _positive(), "lr": _positive(),
    "adam_eps": _positive(), "time_budget_s": Rule(float, low=0, note="0: no limit"),
    "eval_every": _count(0, note="0: no periodic evaluation"), "eval_learners": _count(), "eval_episodes": _count(),
    "checkpoint_every_s": Rule(float, low=0), "checkpoint_every": _count(0, note="0: only by time"),
    "threads": Rule(int, low=1, high=cpu_cores, note="this machine's cores"),
    "eval_max_steps": _count(0, high=MAX_EPISODE_STEPS, note="0: the environment's own limit"),
    "reward_clip": Rule(float, low=0, note="0: no clip"), "reward_scale": _positive(note="1: the game's rewards"),
    "precision": Rule(str, choices=("float32", "bfloat16", "auto")), "device": Rule(str, required=True),
}
"""The rules of the settings every run has (and :class:`~distillhub.fidelity.ppo.PPOConfig`'s, its PPO fields)."""
# the paper's largest dataset has 512 instances; --k above limits.MAX_K is refused by the memory estimate or by
# check_run, which knows the task's k_min (k = 0)
PPMO_RULES: dict[str, Rule] = {
    **COMMON_RULES, "k": _count(0, note="0: the task's k_min"), "meta_epochs": _count(0),
    "distribution": Rule(str, required=True), "inner_lr": _positive(), "inner_lr_min": _positive(),
    "inner_lr_lr": Rule(float, low=0, note="0: --lr"), "label_lr": Rule(float, low=0, note="0: --lr"),
    "x_init": Rule(str, choices=("normal", "states")), "y_init": Rule(str, choices=("normal", "zeros")),
    "encoder_level": Rule(int, low=0, high=4, note="5 would leave no learner: that is plain RL, `distillhub rl atari`"),
    "init_from": Rule(str), "final_learners": _count(), "final_episodes": _count(),
    "critic": Rule(str, choices=("auto", "separate", "encoder")),
}
PPO_RULES: dict[str, Rule] = {
    **COMMON_RULES, "epochs": _count(0), "learner": Rule(str, required=True), "final_learners": _count(),
    "final_episodes": _count(),
}


@dataclass
class _Common:
    family: str = "cartpole"
    """Task family: cartpole, atari, mujoco, gym or one a package registers (the CLI's positional argument)."""
    dims: int = 2
    """Degrees of freedom of N-D cart-pole (observation 4N, actions 2N)."""
    game: str = "Pong"
    """Atari game: any ALE game with a <Game>NoFrameskip-v4 id, any case (Pong, Centipede, SpaceInvaders, Breakout,
    Seaquest; a misspelt name lists them all)."""
    env: str = "Hopper-v4"
    """gymnasium environment id: MuJoCo (-v4 as the paper, or -v5), or for the gym family any registered
    environment with a flat Box observation (Acrobot-v1, Pendulum-v1)."""
    seed: int = 0
    """Seed of every random generator of the run (inits, rollouts, minibatches)."""
    n_envs: int = 10
    """Parallel environments per rollout."""
    n_steps: int = 200
    """Steps per environment per rollout."""
    policy_epochs: int = 4
    """Passes over each rollout."""
    minibatch: int = 512
    """Minibatch size of each policy/critic update."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip: float = 0.2
    """PPO ratio clip (0.2 for cart-pole; the authors used 0.1 on Atari and MuJoCo)."""
    ent_coef: float = 0.01
    """Entropy bonus coefficient (computed from the re-trained policy, so it has a gradient)."""
    vf_coef: float = 0.5
    """Value-loss coefficient of the critic."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip of every update."""
    lr: float = 2.5e-4
    """Adam learning rate (dataset, critic, and the PPO policy)."""
    adam_eps: float = 1e-5
    """Adam epsilon."""
    time_budget_s: float = 0.0
    """Stop after this many seconds of training steps (0: no limit; the run then stops at meta_epochs). Periodic
    evaluations, checkpoints and the final evaluation are not counted, so wall time is longer."""
    eval_every: int = 100
    """Evaluate the current policy/dataset every this many (meta-)epochs."""
    eval_learners: int = 50
    """Learners (PPMO) or policy copies (PPO) in each periodic evaluation."""
    eval_episodes: int = 10
    """Episodes per learner in each periodic evaluation."""
    checkpoint_every_s: float = 180.0
    """Write a checkpoint at least this often (seconds); one is always written at the end."""
    checkpoint_every: int = 0
    """Also write a checkpoint every this many (meta-)epochs (0: only by time)."""
    threads: int = 1
    """torch CPU threads (small tensors run fastest on one)."""
    eval_max_steps: int = 0
    """Cap on the agent steps of each periodic-evaluation episode (0: the environment's own limit)."""
    reward_clip: float = 0.0
    """Train on rewards clipped to [-c, c] (0: raw rewards). Atari trains on clipped rewards as DQN and CleanRL
    do (Centipede's raw rewards run from 1 to 900, and a value loss in the thousands swamps the encoder's
    gradients); scores are always the raw game score."""
    reward_scale: float = 1.0
    """Multiply each reward by this before any --reward-clip (1: the game's own rewards). With --reward-clip 0 a
    scale such as 0.01 trains on the game's score at a value scale the critic can fit: clipping counts every
    scoring event as 1, so Centipede's 1-point mushroom weighs as much as its 600-point spider, and a policy
    that holds UP+FIRE (the most hits a step) beats one that holds DOWN+FIRE (the most points a step)."""
    precision: str = "float32"
    """Compute dtype of the networks' forward passes (float32, bfloat16 by autocast, or auto; parameters,
    optimiser state and losses stay float32). bfloat16 runs Atari's convolutions about 3x faster on CPUs with
    AMX / AVX512-BF16 and on GPUs; elsewhere torch emulates it and it is slower (1.5x on an AVX512 Xeon
    without them). auto: bfloat16 where the device has it natively, else float32; run.json records the
    choice, and a resumed run keeps it."""
    device: str = "cpu"
    """Where the networks and their updates run (PPMO's dataset, learners, critic and meta-gradient; PPO's policy and
    critic), and the periodic and final evaluations: cpu, cuda, cuda:N or auto (CUDA when there is one). The
    environments and the random generators stay on the CPU (observations go to the device, actions come back), so the
    draws are the same on every device; checkpoints hold CPU tensors, so a run may resume on another device. On a GPU
    the numbers differ from the CPU's by float rounding (a long run drifts apart, as on two machines), and an
    evaluation draws its episodes from the device's generator."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Refuse, in one line naming the setting, a value out of its :class:`Rule` (type, range, choices) or
        contradicting another; called when the settings are made (and by ``dataclasses.replace``)."""
        check_fields(self, self._rules())
        from distillhub.families import get_family

        get_family(self.family)  # an unknown family lists the known ones

    def _rules(self) -> Mapping[str, Rule]:
        return COMMON_RULES


@dataclass
class PPMOSettings(_Common):
    """PPMO distillation (docs/protocol.md#ppmo, the paper's Algorithms 1 and 2) on any task family."""

    k: int = 0
    """Dataset instances (0: the task's k_min, e.g. N + 1 on N-D cart-pole, 4 on Pong)."""
    meta_epochs: int = 20000
    """Meta-epochs to run (each: one sampled learner, one rollout, policy_epochs passes)."""
    distribution: str = "lambda"
    """Learner distribution Lambda the dataset is distilled for."""
    inner_lr: float = 0.02
    """Initial learned inner learning rate."""
    inner_lr_min: float = 1e-6
    """Floor of the learned inner learning rate."""
    inner_lr_lr: float = 0.0
    """Adam learning rate of the inner lr alone (0: --lr, like the rest of the dataset). Adam moves a lone
    scalar by about its full lr every update whatever the gradient's size, so 16 updates a meta-epoch at
    2.5e-4 can drive the inner lr from 0.02 to its floor in under 100 meta-epochs while the labels are
    still noise (seen on InvertedDoublePendulum); a smaller rate gives the labels time to become useful."""
    label_lr: float = 0.0
    """Adam learning rate of the labels y alone (0: --lr, like the rest of the dataset). With MSE labels a
    policy's logits are about 2 * inner_lr / (k * A) times the labels (times feature dot products), so a
    policy sharpens only as fast as Adam moves y, about --lr per update: at 2.5e-4, thousands of meta-epochs
    on Atari. A larger rate lets the labels commit sooner to the actions that pay (Centipede: its fire
    actions), though the noise in their gradient grows with it."""
    x_init: str = "normal"
    """Initial x: 'normal' (standard normal) or 'states' (real environment states)."""
    y_init: str = "normal"
    """Initial labels y: 'normal' (standard normal) or 'zeros' (the first learners are uniform policies: no
    random action preferences to unlearn before the useful ones grow)."""
    encoder_level: int = 0
    """Atari: layers [0, l) of alpha_a form an encoder distilled with the dataset (0: full distillation)."""
    init_from: str = ""
    """Start from this dataset (x, y, inner lr and the first encoder_level encoder layers): a run folder, a
    dataset folder or a name such as centipede-k10-l4, e.g. the dataset of a level-(l+1) run for the
    encoder-rollback ladder. On Atari also a `distillhub rl atari` run folder of the same game: the first
    encoder_level layers of its alpha_a policy become the encoder (not the paper's setting)."""
    final_learners: int = 100
    """Learners in the final evaluation written to the card."""
    final_episodes: int = 100
    """Episodes per learner in the final evaluation."""
    critic: str = "auto"
    """Atari value network: 'separate' (its own alpha_a-shaped CNN, as the paper), 'encoder' (alpha_a's
    layers [l, 5) above the distilled encoder, trained with it in one backward pass, CleanRL's shared
    trunk; skips the critic's convolutions), or 'auto' ('encoder' when encoder_level >= 1, else 'separate')."""

    def _rules(self) -> Mapping[str, Rule]:
        return PPMO_RULES

    def validate(self) -> None:
        level = self.encoder_level
        if isinstance(level, int) and not isinstance(level, bool) and not 0 <= level <= 4:
            raise InvalidSettingsError(f"--encoder-level must be 0..4 (5 would leave no learner: that is plain RL, "
                                       f"`distillhub rl atari`), got {level}")
        super().validate()
        from distillhub.families import get_family
        from distillhub.learners.distributions import get_distribution

        if self.encoder_level and not get_family(self.family).max_encoder_level:
            raise InvalidSettingsError("--encoder-level applies to Atari only (alpha_a's five layers)")
        if self.critic == "encoder" and not self.encoder_level:
            raise InvalidSettingsError("--critic encoder needs an encoder: pass --encoder-level 1..4 (or --critic separate)")
        if self.inner_lr < self.inner_lr_min:
            raise InvalidSettingsError(f"--inner-lr {self.inner_lr:g} is below its floor --inner-lr-min "
                                       f"{self.inner_lr_min:g}: raise --inner-lr or lower --inner-lr-min")
        get_distribution(self.distribution)  # an unknown name or a malformed spec, in one line


@dataclass
class PPOSettings(_Common):
    """PPO trained directly on the environment (CleanRL-style defaults)."""

    epochs: int = 2000
    """PPO iterations (one rollout and policy_epochs passes each)."""
    learner: str = "mlp(L=2,h=64,act=tanh,init=orthogonal)"
    """The policy network's learner spec (on Atari its init and gains apply to alpha_a)."""
    final_learners: int = 10
    """Copies of the final policy in the final evaluation."""
    final_episodes: int = 100
    """Episodes per copy in the final evaluation."""

    def _rules(self) -> Mapping[str, Rule]:
        return PPO_RULES

    def validate(self) -> None:
        super().validate()
        from distillhub.learners.spec import LearnerSpec

        LearnerSpec.parse(self.learner)  # a malformed spec, in one line


def run_bytes(settings: PPMOSettings | PPOSettings, task: Task) -> float:
    """An upper estimate of the bytes a PPMO or PPO run of ``settings`` on ``task`` holds at its peak: the
    dataset with its gradient and Adam state, the learner (or policy) and the critic many times over (the
    meta-gradient runs through the inner step), a minibatch's activations, the rollout, the training
    environments, and the largest of its periodic and final evaluation cells (as the evaluator sizes them)."""
    import torch

    from distillhub.evaluate.guards import cell_bytes
    from distillhub.learners.spec import LearnerSpec

    s = settings
    d, a = task.obs_dim, task.n_actions
    if isinstance(s, PPMOSettings):
        from distillhub.learners.distributions import get_distribution

        k, level = s.k or task.k_min, s.encoder_level
        specs = get_distribution(s.distribution).sample(8, torch.Generator().manual_seed(0))
    else:
        k, level, specs = 0, 0, [LearnerSpec.parse(s.learner)]
    params, width, act = task.impl.learner_cost(task, specs, level)
    critic = task.impl.learner_cost(task, [LearnerSpec(family=specs[0].family)], 0)[0]
    rollout = float(s.n_envs) * s.n_steps
    minibatch = min(float(s.minibatch), rollout)
    training = (32.0 * k * (d + a) + 48.0 * params + 16.0 * critic + 24.0 * minibatch * (act + width + d)
                + 12.0 * k * act + 12.0 * rollout * (d + a + 8) + float(s.n_envs) * task.impl.slot_bytes(task, width, True))
    cells = [cell_bytes(task, n_learners=n, n_episodes=m, k=k, specs=specs, level=level,
                        chunk=n if task.action_space == "continuous" else max(1, 20_000 // m))
             for n, m in ((s.eval_learners, s.eval_episodes), (s.final_learners, s.final_episodes))]
    return training + max(cells)


def check_run(settings: PPMOSettings | PPOSettings, task: Task) -> None:
    """What a run's settings need its task for, checked before anything is allocated: its memory estimate
    (:func:`run_bytes`) against the memory limit, and a dataset size (``--k``, or the task's k_min) that an
    artifact may hold."""
    from distillhub.limits import MAX_K, check_memory, format_bytes

    s = settings
    k = getattr(s, "k", 0) or task.k_min
    what = (f"this run ({task.label}, k = {k}, {s.n_envs} envs x {s.n_steps} steps)" if isinstance(s, PPMOSettings)
            else f"this run ({task.label}, {s.n_envs} envs x {s.n_steps} steps)")
    check_memory(run_bytes(s, task), what, fix="use a smaller --k, --dims, --n-envs, --n-steps or evaluation, "
                 "or raise --memory-limit")
    if isinstance(s, PPMOSettings) and k > MAX_K:
        why = f"--k {s.k}" if s.k else f"the task's k_min ({k})"
        raise InvalidSettingsError(f"{why} is above the {MAX_K} instances a dataset may hold "
                                   f"({format_bytes(4.0 * k * task.obs_dim)} of x alone); distil a smaller dataset")


def field_defaults(cls: type) -> dict[str, Any]:
    """Every field's own default (before any family's)."""
    return {f.name: f.default for f in fields(cls)}


def family_defaults(cls: type, family: str) -> dict[str, Any]:
    """Defaults of ``cls`` for ``family`` (only the fields ``cls`` has)."""
    from distillhub.families import get_family

    names = {f.name for f in fields(cls)}
    return {k: v for k, v in get_family(family).settings_defaults.items() if k in names}


def _field_docs(cls: type) -> dict[str, str]:
    """Field docstrings (the string literal after each field) read from the source."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        node = ast.parse(inspect.getsource(klass)).body[0]  # the class definition
        for a, b in pairwise(node.body if isinstance(node, ast.ClassDef) else []):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant)):
                docs[a.target.id] = str(b.value.value)
    return docs


def add_settings_arguments(parser: argparse.ArgumentParser | argparse._ArgumentGroup, cls: type, *,
                           skip: tuple[str, ...] = (), family: str | None = None) -> None:
    """One ``--flag`` per settings field with its docstring as help; ``family`` applies that family's
    defaults and hides the fields that do not apply to it."""
    docs = _field_docs(cls)
    hints = get_type_hints(cls)
    defaults = family_defaults(cls, family) if family else {}
    if family:
        from distillhub.families import get_family

        skip = tuple(skip) + get_family(family).settings_skip
    for f in fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        default = defaults.get(f.name, f.default)
        kind = parse_bool if hints[f.name] is bool else hints[f.name]  # type=bool would make "False" true
        parser.add_argument(flag, type=kind, default=default, dest=f.name,
                            help=f"{' '.join(docs.get(f.name, '').split())} (default: {default})")


def parse_bool(text: str) -> bool:
    """A boolean setting's command-line value: true/false, yes/no, on/off or 1/0 (any case)."""
    value = {"true": True, "yes": True, "on": True, "1": True,
             "false": False, "no": False, "off": False, "0": False}.get(text.strip().lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")
    return value


def settings_from_args(cls: type, args: argparse.Namespace, **overrides: Any):
    values = {f.name: getattr(args, f.name) for f in fields(cls) if hasattr(args, f.name)}
    values.update(overrides)
    return cls(**values)
