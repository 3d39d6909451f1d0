"""Learner specs: architectures and initialisations described as data.

A spec round-trips through a string, ``mlp(L=2,h=64,act=tanh,init=orthogonal)``, and through a
dict, so a card, a CLI flag and a NAS script all describe learners the same way.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, replace
from typing import Any

from distillhub.errors import InvalidSpecError

__all__ = ["LearnerSpec", "ACTIVATIONS", "INITS", "HIDDEN_GAIN", "OUTPUT_GAIN"]

ACTIVATIONS = ("tanh", "relu", "linear")
INITS = ("orthogonal", "xavier")
HIDDEN_GAIN = math.sqrt(2.0)
OUTPUT_GAIN = 0.01

_SPEC_RE = re.compile(r"^\s*(\w+)\s*\((.*)\)\s*$")


@dataclass(frozen=True)
class LearnerSpec:
    """One MLP learner: ``L`` hidden layers of width ``h``, activation ``act`` between them.

    ``init`` is ``orthogonal`` or ``xavier`` (normal) with gain sqrt(2) on hidden layers and
    ``out_gain`` (0.01) on the output layer, biases zero; ``gain`` overrides every layer's gain,
    the output layer's included. ``L = 0`` is a single linear layer.
    """

    L: int = 2
    h: int = 64
    act: str = "tanh"
    init: str = "orthogonal"
    gain: float | None = None
    out_gain: float = OUTPUT_GAIN
    family: str = "mlp"

    def __post_init__(self) -> None:
        if self.family != "mlp":
            raise InvalidSpecError(f"unknown learner family `{self.family}`; known: mlp")
        if not isinstance(self.L, int) or isinstance(self.L, bool) or self.L < 0:
            raise InvalidSpecError(f"learner depth L must be an integer >= 0, got {self.L!r}")
        if not isinstance(self.h, int) or isinstance(self.h, bool) or self.h < 1:
            raise InvalidSpecError(f"learner width h must be an integer >= 1, got {self.h!r}")
        if self.act not in ACTIVATIONS:
            raise InvalidSpecError(f"unknown activation `{self.act}`; known: {', '.join(ACTIVATIONS)}")
        if self.init not in INITS:
            raise InvalidSpecError(f"unknown initialisation `{self.init}`; known: {', '.join(INITS)}")
        for key in ("gain", "out_gain"):
            value = getattr(self, key)
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InvalidSpecError(f"learner {key} must be a finite positive number, got {value!r}")

    def layer_gains(self) -> list[float]:
        """The init gain of each of the ``L + 1`` layers."""
        if self.gain is not None:
            return [float(self.gain)] * (self.L + 1)
        return [HIDDEN_GAIN] * self.L + [float(self.out_gain)]

    def widths(self, in_dim: int, out_dim: int) -> list[int]:
        return [in_dim] + [self.h] * self.L + [out_dim]

    def n_params(self, in_dim: int, out_dim: int) -> int:
        w = self.widths(in_dim, out_dim)
        return sum(a * b + b for a, b in zip(w[:-1], w[1:]))

    def __str__(self) -> str:
        parts = [f"L={self.L}", f"h={self.h}", f"act={self.act}", f"init={self.init}"]
        if self.gain is not None:
            parts.append(f"gain={float(self.gain)!r}")
        if self.out_gain != OUTPUT_GAIN:
            parts.append(f"out_gain={float(self.out_gain)!r}")
        return f"{self.family}({','.join(parts)})"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LearnerSpec:
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise InvalidSpecError(f"unknown learner spec field(s): {', '.join(sorted(unknown))}")
        return cls(**d)

    @classmethod
    def parse(cls, text: str) -> LearnerSpec:
        """Parse ``mlp(L=2,h=64,act=tanh,init=orthogonal,gain=1)``; omitted fields take defaults."""
        m = _SPEC_RE.match(text)
        if not m:
            raise InvalidSpecError(f"malformed learner spec `{text}`: expected e.g. `mlp(L=2,h=64,act=tanh)`")
        kwargs: dict[str, Any] = {"family": m.group(1)}
        body = m.group(2).strip()
        for item in (p.strip() for p in body.split(",")) if body else []:
            if not item:
                raise InvalidSpecError(f"malformed learner spec `{text}`: empty field between commas")
            key, sep, value = item.partition("=")
            key, value = key.strip(), value.strip()
            if not sep or not value:
                raise InvalidSpecError(f"malformed learner spec `{text}`: `{item}` is not key=value")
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
        return cls(**kwargs)

    def replace(self, **changes: Any) -> LearnerSpec:
        return replace(self, **changes)
