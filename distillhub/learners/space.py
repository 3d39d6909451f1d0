"""Architecture search spaces as data: what a NAS study samples, written as YAML.

A space names the values of each learner-spec field (:class:`~distillhub.learners.spec.LearnerSpec`)::

    name: mlp
    family: mlp
    L: {low: 0, high: 4}                  # hidden layers, integers uniform in [0, 4]
    h: {low: 8, high: 512, log: true}     # width, integers log-uniform in [8, 512]
    act: [tanh, relu, elu, leaky_relu, identity]
    init: [orthogonal, xavier, kaiming, default]
    out_gain: [0.01, 0.1, 1.0]

A field is a list of choices (uniform), a range ``{low, high}`` (integers when both bounds are
integers, else floats; ``log: true`` samples the logarithm uniformly), or a single value. Fields not
named keep the spec's defaults. ``h`` and ``act`` mean nothing without a hidden layer, so an ``L = 0``
architecture is stored with the defaults (``h=64``, ``act=tanh``): every architecture has exactly one
id, its spec string, and the space samples each id at most once.

``family: nature_cnn`` is the Atari variant (alpha_a's fixed shape; ``act``, ``init``, ``gain`` and
``out_gain`` vary). Two spaces are built in: ``mlp`` (the one above) and ``nature-cnn``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from distillhub.errors import InvalidSpecError
from distillhub.learners.cost import mlp_params
from distillhub.learners.spec import ACTIVATION_ALIASES, LearnerSpec
from distillhub.limits import check_memory
from distillhub.safeload import read_yaml

__all__ = ["BUILTIN_SPACES", "Choice", "Range", "SearchSpace", "load_space"]

_INT_FIELDS = ("L", "h")
_FLOAT_FIELDS = ("gain", "out_gain")
_STR_FIELDS = ("act", "init")
_FIELDS = {"mlp": ("L", "h", "act", "init", "gain", "out_gain"), "nature_cnn": ("act", "init", "gain", "out_gain")}
_DEPTH_ONLY = ("h", "act")  # fields that only exist when L >= 1

BUILTIN_SPACES: dict[str, dict[str, Any]] = {
    "mlp": {
        "name": "mlp", "family": "mlp",
        "description": "MLPs: 0-4 hidden layers, width 8-512 (log), five activations, four inits, three output gains",
        "L": {"low": 0, "high": 4}, "h": {"low": 8, "high": 512, "log": True},
        "act": ["tanh", "relu", "elu", "leaky_relu", "identity"],
        "init": ["orthogonal", "xavier", "kaiming", "default"],
        "out_gain": [0.01, 0.1, 1.0],
    },
    "nature-cnn": {
        "name": "nature-cnn", "family": "nature_cnn",
        "description": "alpha_a (the Nature CNN) with four activations, four inits and three output gains",
        "act": ["relu", "tanh", "elu", "leaky_relu"],
        "init": ["orthogonal", "xavier", "kaiming", "default"],
        "out_gain": [0.01, 0.1, 1.0],
    },
}


@dataclass(frozen=True)
class Choice:
    """One of ``values``, uniformly."""

    values: tuple[Any, ...]

    def sample(self, rng: np.random.Generator) -> Any:
        return self.values[int(rng.integers(len(self.values)))]

    def suggest(self, trial, name: str) -> Any:
        return trial.suggest_categorical(name, list(self.values))

    def size(self) -> int:
        return len(self.values)

    def to_data(self) -> Any:
        return self.values[0] if len(self.values) == 1 else list(self.values)


@dataclass(frozen=True)
class Range:
    """A value in ``[low, high]``: an integer when both bounds are integers, uniform or log-uniform."""

    low: float
    high: float
    log: bool = False

    @property
    def integer(self) -> bool:
        return isinstance(self.low, int) and isinstance(self.high, int)

    def sample(self, rng: np.random.Generator) -> Any:
        if self.integer and not self.log:
            return int(rng.integers(int(self.low), int(self.high) + 1))
        if self.integer:  # log-uniform over the integers: each integer gets the mass of [v - 1/2, v + 1/2)
            lo, hi = math.log(self.low - 0.5), math.log(self.high + 0.5)
            return min(self.high, max(self.low, round(math.exp(rng.uniform(lo, hi)))))
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))

    def suggest(self, trial, name: str) -> Any:
        if self.integer:
            return trial.suggest_int(name, self.low, self.high, log=self.log)
        return trial.suggest_float(name, self.low, self.high, log=self.log)

    def size(self) -> float:
        return self.high - self.low + 1 if self.integer else math.inf

    def to_data(self) -> dict[str, Any]:
        return {"low": self.low, "high": self.high, **({"log": True} if self.log else {})}


@dataclass(frozen=True)
class SearchSpace:
    """A named set of learner architectures (see the module docstring for the YAML form)."""

    name: str
    family: str = "mlp"
    dims: dict[str, Choice | Range] = field(default_factory=dict)
    description: str = ""

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: Any, *, where: str = "search space") -> SearchSpace:
        if not isinstance(d, dict):
            raise InvalidSpecError(f"{where}: expected a mapping of spec fields (e.g. `L: {{low: 0, high: 4}}`), "
                                   f"got {type(d).__name__}")
        d = dict(d)
        name = str(d.pop("name", "space"))
        family = d.pop("family", "mlp")
        description = str(d.pop("description", ""))
        if family not in _FIELDS:
            raise InvalidSpecError(f"{where}: unknown family `{family}`; known: {', '.join(_FIELDS)}")
        known = _FIELDS[family]
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise InvalidSpecError(f"{where}: unknown field(s) {', '.join(unknown)}; a {family} space has "
                                   f"{', '.join(known)} (and name, family, description)")
        if not d:
            raise InvalidSpecError(f"{where}: the space is empty; give at least one field, e.g. `L: {{low: 0, high: 4}}`")
        dims = {k: _dimension(k, d[k], where) for k in known if k in d}
        space = cls(name, family, dims, description)
        space.base_spec()  # every fixed value must make a valid spec
        for k, dim in dims.items():  # and so must every choice and both bounds
            for v in (dim.values if isinstance(dim, Choice) else (dim.low, dim.high)):
                space._spec({k: v})
        space.check_memory(where)
        return space

    def largest(self) -> LearnerSpec:
        """The space's largest architecture: the deepest ``L`` and the widest ``h`` it allows (the defaults where
        it does not vary them)."""
        if self.family != "mlp":
            return self.base_spec()
        values: dict[str, Any] = {}
        for k in ("L", "h"):
            dim = self.dims.get(k)
            if dim is not None:
                values[k] = int(max(dim.values) if isinstance(dim, Choice) else dim.high)
        if values.get("L", LearnerSpec.L) == 0:
            return self._spec({"L": 0})
        return self._spec(values)

    def check_memory(self, where: str = "search space") -> None:
        """Refuse a space whose largest learner could not be held within the memory limit even on the smallest
        task (one input, one output): its float32 weights and their gradient (``h: {low: 1, high: 10**12}`` is
        refused here, before any learner is built)."""
        spec = self.largest()
        if spec.family != "mlp":
            return
        need = 2 * 4 * mlp_params(spec.L, spec.h, 1, 1)
        check_memory(need, f"{where}: its largest learner {spec}, even on a task of one input and one output,",
                     fix="lower the high bounds of L and h")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "family": self.family}
        if self.description:
            out["description"] = self.description
        return {**out, **{k: v.to_data() for k, v in self.dims.items()}}

    # ------------------------------------------------------------------ specs
    def base_spec(self) -> LearnerSpec:
        base: dict[str, Any] = {"family": self.family, **({"act": "relu"} if self.family == "nature_cnn" else {})}
        try:
            return LearnerSpec(**base)
        except InvalidSpecError as exc:
            raise InvalidSpecError(f"search space `{self.name}`: {exc}") from None

    def _spec(self, values: dict[str, Any]) -> LearnerSpec:
        values = dict(values)
        if values.get("act") in ACTIVATION_ALIASES:
            values["act"] = ACTIVATION_ALIASES[values["act"]]
        if self.family == "mlp" and values.get("L", LearnerSpec.L) == 0:  # one id per architecture
            for k in _DEPTH_ONLY:
                values.pop(k, None)
        try:
            return self.base_spec().replace(**values)
        except (InvalidSpecError, TypeError) as exc:
            raise InvalidSpecError(f"search space `{self.name}`: {values} is not a valid learner: {exc}") from None

    def sample_one(self, rng: np.random.Generator) -> LearnerSpec:
        """One architecture: the fields drawn in the space's order, ``h`` and ``act`` only when ``L >= 1``."""
        values: dict[str, Any] = {}
        for k, dim in self.dims.items():
            if k in _DEPTH_ONLY and self.family == "mlp" and values.get("L", LearnerSpec.L) == 0:
                continue
            values[k] = dim.sample(rng)
        return self._spec(values)

    def sample(self, n: int, seed: int = 0, *, unique: bool = True) -> list[LearnerSpec]:
        """``n`` architectures drawn from ``numpy.random.SeedSequence(seed)``: the same list for the same
        seed, and a larger ``n`` extends a smaller one. With ``unique`` each architecture appears once
        (later draws of an id already taken are skipped), so a space must hold at least ``n`` of them."""
        if not isinstance(n, int) or n < 1:
            raise InvalidSpecError(f"the number of architectures must be a positive integer, got {n!r}")
        size = self.size()
        if unique and n > size:
            raise InvalidSpecError(f"search space `{self.name}` holds only {size} distinct "
                                   f"architecture{'s' * (size != 1)}; ask for at most {size}")
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        out: list[LearnerSpec] = []
        seen: set[str] = set()
        tries = 0
        while len(out) < n:
            spec = self.sample_one(rng)
            tries += 1
            if unique and str(spec) in seen:
                if tries > 1000 * n:
                    raise InvalidSpecError(f"search space `{self.name}`: could not draw {n} distinct architectures")
                continue
            seen.add(str(spec))
            out.append(spec)
        return out

    def suggest(self, trial) -> LearnerSpec:
        """The architecture an Optuna ``trial`` suggests (``suggest_int``/``_float``/``_categorical`` on the
        same fields and ranges; ``h`` and ``act`` only when ``L >= 1``, which TPE's ``group=True`` models)."""
        values: dict[str, Any] = {}
        for k, dim in self.dims.items():
            if k in _DEPTH_ONLY and self.family == "mlp" and values.get("L", LearnerSpec.L) == 0:
                continue
            values[k] = dim.suggest(trial, k)
        return self._spec(values)

    def size(self) -> float:
        """How many distinct architectures the space holds (``inf`` with a float range)."""
        if self.family != "mlp" or "L" not in self.dims:
            return math.prod(d.size() for d in self.dims.values())
        rest = math.prod(d.size() for k, d in self.dims.items() if k not in ("L", *_DEPTH_ONLY))
        deep = math.prod(d.size() for k, d in self.dims.items() if k in _DEPTH_ONLY)
        depths = self.dims["L"]
        if isinstance(depths, Range) and not depths.integer:
            return math.inf
        if isinstance(depths, Choice):  # counted without building a range of depths (L may reach 10^9)
            shallow, count = int(0 in depths.values), len(set(depths.values))
        else:
            shallow, count = int(depths.low <= 0 <= depths.high), int(depths.high) - int(depths.low) + 1
        return rest * (shallow + (count - shallow) * deep)

    def __contains__(self, spec: LearnerSpec) -> bool:
        if spec.family != self.family:
            return False
        for k, dim in self.dims.items():
            if k in _DEPTH_ONLY and self.family == "mlp" and spec.L == 0:
                continue
            v = getattr(spec, k)
            if isinstance(dim, Choice):
                if v not in [ACTIVATION_ALIASES.get(c, c) if isinstance(c, str) else c for c in dim.values]:
                    return False
            elif v is None or not dim.low <= v <= dim.high:
                return False
        return True


def _dimension(key: str, value: Any, where: str) -> Choice | Range:
    label = f"{where}: field `{key}`"
    if isinstance(value, dict):
        extra = sorted(set(value) - {"low", "high", "log"})
        if extra or "low" not in value or "high" not in value:
            raise InvalidSpecError(f"{label}: a range is {{low: ..., high: ...}} with optional `log: true`"
                                   + (f" (unknown key(s) {', '.join(extra)})" if extra else ""))
        low, high, log = value["low"], value["high"], value.get("log", False)
        for v in (low, high):
            if isinstance(v, str) and _number_text(v):
                raise InvalidSpecError(f"{label}: `{v}` is text to YAML (it reads 1e12 as a string; 1.0e+12 is a float): "
                                       f"write the bound as {'an integer such as 1000000' if key in _INT_FIELDS else 'a number such as 0.5'}")
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (low, high)):
            raise InvalidSpecError(f"{label}: low and high must be finite numbers, got {low!r} and {high!r}")
        if not isinstance(log, bool):
            raise InvalidSpecError(f"{label}: log must be true or false, got {log!r}")
        if low > high:
            raise InvalidSpecError(f"{label}: low ({low}) is above high ({high})")
        if log and low <= 0:
            raise InvalidSpecError(f"{label}: a log range needs low > 0, got {low}")
        if key in _INT_FIELDS and not (isinstance(low, int) and isinstance(high, int)):
            raise InvalidSpecError(f"{label}: {key} is an integer; give integer bounds")
        if key in _STR_FIELDS:
            raise InvalidSpecError(f"{label}: {key} is a name; give a list of choices")
        if key in _FLOAT_FIELDS:
            low, high = float(low), float(high)
        return Range(low, high, log)
    values = value if isinstance(value, (list, tuple)) else [value]
    if not values:
        raise InvalidSpecError(f"{label}: the list of choices is empty")
    if len(set(map(repr, values))) != len(values):
        raise InvalidSpecError(f"{label}: a choice is listed twice")
    if key in _FLOAT_FIELDS:
        values = [float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v for v in values]
    return Choice(tuple(values))


def _number_text(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_space(ref: str | os.PathLike | dict | SearchSpace) -> SearchSpace:
    """A space by built-in name (``mlp``, ``nature-cnn``), YAML file, or mapping."""
    if isinstance(ref, SearchSpace):
        return ref
    if isinstance(ref, dict):
        return SearchSpace.from_dict(ref)
    text = str(ref)
    if text in BUILTIN_SPACES:
        return SearchSpace.from_dict(BUILTIN_SPACES[text], where=f"built-in space `{text}`")
    path = Path(text).expanduser()
    if path.suffix in (".yaml", ".yml", ".json") or path.exists() or path.is_symlink():
        if not (path.exists() or path.is_symlink()):
            raise InvalidSpecError(f"search space file {path} not found; built-in spaces: {', '.join(BUILTIN_SPACES)}")
        data = read_yaml(path, what=f"search space {path}", kind="search space", error=InvalidSpecError)
        if isinstance(data, dict) and "space" in data and isinstance(data["space"], dict):
            data = data["space"]  # a definition that embeds its space
        space = SearchSpace.from_dict(data, where=f"search space {path}")
        return space if "name" in (data or {}) else SearchSpace(path.stem, space.family, space.dims, space.description)
    from distillhub.errors import did_you_mean

    raise InvalidSpecError(f"unknown search space `{text}`{did_you_mean(text, BUILTIN_SPACES)}: name a built-in space "
                           f"({', '.join(BUILTIN_SPACES)}) or a YAML file")
