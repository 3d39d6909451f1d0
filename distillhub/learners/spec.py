"""Learner specs: architectures and initialisations described as data.

A spec round-trips through a string, ``mlp(L=2,h=64,act=tanh,init=orthogonal)``, and through a
dict, so a card, a CLI flag and a NAS script all describe learners the same way.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, replace
from itertools import pairwise
from typing import Any

from distillhub.errors import DistillhubTypeError, InvalidSpecError

__all__ = [
    "ACTIVATIONS",
    "ACTIVATION_ALIASES",
    "HIDDEN_GAIN",
    "INITS",
    "LEAKY_RELU_SLOPE",
    "OUTPUT_GAIN",
    "LearnerSpec",
]

# ``linear`` is no activation at all (the identity); ``leaky_relu`` has torch's default slope
ACTIVATIONS = ("tanh", "relu", "linear", "elu", "leaky_relu")
ACTIVATION_ALIASES = {"identity": "linear"}  # accepted when parsing; a spec always names the canonical one
INITS = ("orthogonal", "xavier", "kaiming", "default")
HIDDEN_GAIN = math.sqrt(2.0)
OUTPUT_GAIN = 0.01
LEAKY_RELU_SLOPE = 0.01
FAMILIES = ("mlp", "nature_cnn")
_DEFAULT_ACT = {"mlp": "tanh", "nature_cnn": "relu"}
# alpha_a on [4, 84, 84] frames: (parameters, multiply-adds) of conv0..2 and the 3136 -> 512 layer
_NATURE_CNN_BODY = [(4 * 64 * 32 + 32, 400 * 32 * 256), (32 * 16 * 64 + 64, 81 * 64 * 512),
                    (64 * 9 * 64 + 64, 49 * 64 * 576), (3136 * 512 + 512, 3136 * 512)]

_SPEC_RE = re.compile(r"^\s*(\w+)\s*\((.*)\)\s*$")


@dataclass(frozen=True)
class LearnerSpec:
    """One MLP learner: ``L`` hidden layers of width ``h``, activation ``act`` between them.

    ``act`` is ``tanh``, ``relu``, ``elu``, ``leaky_relu`` (slope 0.01) or ``linear`` (no activation;
    ``identity`` is accepted as another name for it and stored as ``linear``, so one architecture has one
    spec string). ``init`` is ``orthogonal``, ``xavier`` (normal, std = gain * sqrt(2 / (fan_in + fan_out)))
    or ``kaiming`` (normal, std = gain / sqrt(fan_in); at gain sqrt(2) this is ``kaiming_normal_`` for
    ReLU), with gain sqrt(2) on hidden layers and ``out_gain`` (0.01) on the output layer, biases zero.
    ``default`` is what a fresh ``torch.nn.Linear`` gets (weights and biases uniform in
    +-1/sqrt(fan_in)), multiplied by the layer's gain: 1 on hidden layers and ``out_gain`` on the output,
    so ``mlp(init=default,out_gain=1.0)`` is exactly a stack of ``nn.Linear`` layers (scaling the output
    layer down is the point of ``out_gain`` for every init). ``gain`` overrides every layer's gain, the
    output layer's included. ``L = 0`` is a single linear layer.

    ``family="nature_cnn"`` is alpha_a, the Nature CNN of the Atari learners, whose shape is fixed (``L`` and
    ``h`` are not part of it) and whose ``act`` (ReLU unless given) follows every layer but the last;
    ``init`` and the gains apply to its convolutions and linear layers alike. An ``mlp`` spec on an Atari
    dataset keeps its old meaning: alpha_a with that spec's init and gains (ReLU).
    """

    L: int = 2
    h: int = 64
    # None picks the family's (tanh for mlp, relu for nature_cnn): after __post_init__ it is always a name
    act: str = None  # type: ignore[assignment]
    init: str = "orthogonal"
    gain: float | None = None
    out_gain: float = OUTPUT_GAIN
    family: str = "mlp"

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise InvalidSpecError(f"unknown learner family `{self.family}`; known: {', '.join(FAMILIES)}")
        if self.act is None:
            object.__setattr__(self, "act", _DEFAULT_ACT[self.family])
        if isinstance(self.act, str) and self.act in ACTIVATION_ALIASES:
            object.__setattr__(self, "act", ACTIVATION_ALIASES[self.act])
        if self.family == "nature_cnn" and (self.L, self.h) != (2, 64):
            raise InvalidSpecError("a nature_cnn learner has alpha_a's fixed shape; L and h are not among its fields")
        if not isinstance(self.L, int) or isinstance(self.L, bool) or self.L < 0:
            raise InvalidSpecError(f"learner depth L must be an integer >= 0, got {self.L!r}")
        if not isinstance(self.h, int) or isinstance(self.h, bool) or self.h < 1:
            raise InvalidSpecError(f"learner width h must be an integer >= 1, got {self.h!r}")
        if self.act not in ACTIVATIONS:
            raise InvalidSpecError(f"unknown activation `{self.act}`; known: {', '.join(ACTIVATIONS + tuple(ACTIVATION_ALIASES))}")
        if self.init not in INITS:
            raise InvalidSpecError(f"unknown initialisation `{self.init}`; known: {', '.join(INITS)}")
        for key in ("gain", "out_gain"):
            value = getattr(self, key)
            if value is not None and (isinstance(value, bool) or not (
                    isinstance(value, (int, float)) and math.isfinite(value) and value > 0)):
                raise InvalidSpecError(f"learner {key} must be a finite positive number, got {value!r}")

    @property
    def hidden_gain(self) -> float:
        """The init gain of a hidden layer: ``gain``, else sqrt(2) (1 with ``init=default``: torch's own scale)."""
        if self.gain is not None:
            return float(self.gain)
        return 1.0 if self.init == "default" else HIDDEN_GAIN

    @property
    def output_gain(self) -> float:
        """The init gain of the output layer: ``gain``, else ``out_gain``."""
        return float(self.gain) if self.gain is not None else float(self.out_gain)

    def layer_gains(self) -> list[float]:
        """The init gain of each of the ``L + 1`` layers."""
        return [self.hidden_gain] * self.L + [self.output_gain]

    def flops(self, in_dim: int, out_dim: int) -> int:
        """Multiply-adds times two of one forward pass of one input (biases and activations not counted)."""
        if self.family == "nature_cnn":
            return 2 * (sum(m for _, m in _NATURE_CNN_BODY) + 512 * out_dim)
        w = self.widths(in_dim, out_dim)
        return sum(2 * a * b for a, b in pairwise(w))

    def widths(self, in_dim: int, out_dim: int) -> list[int]:
        if self.family != "mlp":
            raise InvalidSpecError(f"`{self}` is not an MLP: it has no layer widths")
        return [in_dim] + [self.h] * self.L + [out_dim]

    def n_params(self, in_dim: int, out_dim: int) -> int:
        if self.family == "nature_cnn":
            return sum(p for p, _ in _NATURE_CNN_BODY) + 512 * out_dim + out_dim
        w = self.widths(in_dim, out_dim)
        return sum(a * b + b for a, b in pairwise(w))

    def __str__(self) -> str:
        parts = [f"L={self.L}", f"h={self.h}"] if self.family == "mlp" else []
        parts += [f"act={self.act}", f"init={self.init}"]
        if self.gain is not None:
            parts.append(f"gain={float(self.gain)!r}")
        if self.out_gain != OUTPUT_GAIN:
            parts.append(f"out_gain={float(self.out_gain)!r}")
        return f"{self.family}({','.join(parts)})"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LearnerSpec:
        if not isinstance(d, dict):
            raise DistillhubTypeError(f"a learner spec mapping must be a dict such as {{'L': 2, 'h': 64}}, got "
                                      f"{type(d).__name__}", argument="spec")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise InvalidSpecError(f"unknown learner spec field(s): {', '.join(sorted(map(str, unknown)))} "
                                   f"(known: {', '.join(cls.__dataclass_fields__)})")
        return cls(**d)

    @classmethod
    def parse(cls, text: str) -> LearnerSpec:
        """Parse ``mlp(L=2,h=64,act=tanh,init=orthogonal,gain=1)``; omitted fields take defaults. A malformed
        spec is refused naming what is wrong: the unclosed parenthesis, the unknown field, the bad value."""
        if not isinstance(text, str):
            raise DistillhubTypeError(f"a learner spec must be a string such as `mlp(L=2,h=64)`, got "
                                      f"{type(text).__name__}", argument="spec")
        m = _SPEC_RE.match(text)
        problem = _what_is_malformed(text)
        if not m or problem:
            raise InvalidSpecError(f"malformed learner spec `{text}`: {problem or 'not family(key=value,...)'}; "
                                   "expected e.g. `mlp(L=2,h=64,act=tanh)`")
        kwargs: dict[str, Any] = {"family": m.group(1)}
        body = m.group(2).strip()
        for item in (p.strip() for p in body.split(",")) if body else []:
            if not item:
                raise InvalidSpecError(f"malformed learner spec `{text}`: empty field between commas")
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            if not sep or not value:
                raise InvalidSpecError(f"malformed learner spec `{text}`: `{item}` is not key=value")
            if key in kwargs:
                raise InvalidSpecError(f"learner spec `{text}`: field `{key}` is given twice")
            if key in ("L", "h") and kwargs["family"] == "nature_cnn":
                raise InvalidSpecError(f"learner spec `{text}`: a nature_cnn has alpha_a's fixed shape; drop `{key}`")
            if key in ("L", "h"):
                try:
                    kwargs[key] = int(value)
                except ValueError:
                    raise InvalidSpecError(f"learner spec `{text}`: {key} must be an integer, got `{value}`") from None
            elif key in ("gain", "out_gain"):
                try:
                    kwargs[key] = float(value)
                except ValueError:
                    raise InvalidSpecError(f"learner spec `{text}`: {key} must be a number, got `{value}`") from None
            elif key in ("act", "init"):
                kwargs[key] = value
            else:
                raise InvalidSpecError(f"learner spec `{text}`: unknown field `{key}` (known: L, h, act, init, gain, out_gain)")
        try:
            return cls(**kwargs)
        except InvalidSpecError as exc:  # the field's own message, saying which spec it is in
            raise InvalidSpecError(f"learner spec `{text}`: {exc}") from None

    def replace(self, **changes: Any) -> LearnerSpec:
        return replace(self, **changes)


def _what_is_malformed(text: str) -> str | None:
    """Why ``text`` does not read as ``family(key=value,...)``, in a few words (None: its parentheses are fine)."""
    depth = most = groups = 0
    for c in text:
        groups += c == "(" and depth == 0
        depth += {"(": 1, ")": -1}.get(c, 0)
        most = max(most, depth)
        if depth < 0:
            return "a `)` closes no `(`"
    if depth > 0:
        return "a `(` is never closed"
    if "(" not in text:
        return "no `(...)` after the family name"
    if most > 1:
        return "a field's value holds parentheses (values are names and numbers)"
    if not re.match(r"^\s*\w+\s*\(", text):
        return "it must start with the family name (mlp or nature_cnn)"
    if groups > 1 or not text.rstrip().endswith(")"):
        return "text after the closing `)`"
    return None
