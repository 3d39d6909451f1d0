"""Settings of distillation and RL runs: one dataclass each, a docstring per field, CLI-parsable."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, fields
from itertools import pairwise
from typing import Any, get_type_hints

__all__ = [
    "PPMOSettings",
    "PPOSettings",
    "add_settings_arguments",
    "family_defaults",
    "field_defaults",
    "settings_from_args",
]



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
    encoder-rollback ladder."""
    final_learners: int = 100
    """Learners in the final evaluation written to the card."""
    final_episodes: int = 100
    """Episodes per learner in the final evaluation."""
    critic: str = "auto"
    """Atari value network: 'separate' (its own alpha_a-shaped CNN, as the paper), 'encoder' (alpha_a's
    layers [l, 5) above the distilled encoder, trained with it in one backward pass, CleanRL's shared
    trunk; skips the critic's convolutions), or 'auto' ('encoder' when encoder_level >= 1, else 'separate')."""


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
