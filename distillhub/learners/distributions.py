"""Learner distributions (Lambda): how the evaluator and PPMO sample learners.

The paper's six (Table 1) are registered by name; any learner spec string is also a
distribution (every learner has that architecture, only the initialisation is random), and so is any
search space, ``space:NAME`` (every learner's architecture is drawn from it).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import torch

from distillhub.errors import DistillhubTypeError, InvalidSpecError, UnknownNameError
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import MAX_GRID_VALUES

__all__ = [
    "DISTRIBUTIONS",
    "Distribution",
    "check_arch_grid",
    "get_distribution",
    "grid_distributions",
    "parse_arch_grid",
    "space_distribution",
    "split_distributions",
]


@dataclass(frozen=True)
class Distribution:
    """A named way of sampling learner specs; ``note`` says anything a reader must know."""

    name: str
    sampler: Callable[[int, torch.Generator], list[LearnerSpec]]
    description: str = ""
    note: str = ""

    def sample(self, n: int, generator: torch.Generator) -> list[LearnerSpec]:
        return self.sampler(n, generator)


def _fixed(spec: LearnerSpec) -> Callable[[int, torch.Generator], list[LearnerSpec]]:
    return lambda n, g: [spec] * n


def _random_h(n: int, g: torch.Generator) -> list[LearnerSpec]:
    hs = torch.randint(32, 257, (n,), generator=g).tolist()
    return [LearnerSpec(h=h) for h in hs]


def _random_L(n: int, g: torch.Generator) -> list[LearnerSpec]:
    ls = torch.randint(1, 7, (n,), generator=g).tolist()
    return [LearnerSpec(L=L, h=64, act="linear") for L in ls]


LAMBDA = LearnerSpec()

DISTRIBUTIONS: dict[str, Distribution] = {
    d.name: d
    for d in [
        Distribution("lambda", _fixed(LAMBDA), "alpha_c 2x64 tanh, orthogonal (gain sqrt 2, output 0.01)"),
        Distribution("ortho-1", _fixed(LearnerSpec(gain=1.0)), "alpha_c, orthogonal with gain 1 on every layer"),
        Distribution("xe", _fixed(LearnerSpec(init="xavier")), "alpha_c, xavier-normal (gain sqrt 2, output 0.01)"),
        Distribution("xe-1", _fixed(LearnerSpec(init="xavier", gain=1.0)), "alpha_c, xavier-normal with gain 1 on every layer"),
        Distribution("random-h", _random_h, "alpha_c with width h uniform in 32..256 per learner"),
        Distribution(
            "random-L",
            _random_L,
            "1..6 hidden layers of width 64, uniform per learner",
            note="as the authors ran it: purely linear layers (no activation), orthogonal init",
        ),
    ]
}


def space_distribution(ref: str) -> Distribution:
    """Learners drawn independently from a search space (``space:mlp``, or ``space:PATH.yaml``): each
    learner's architecture is a fresh draw, so a dataset distilled for it is distilled for the space."""
    from distillhub.learners.space import load_space

    space = load_space(ref)

    def sampler(n: int, g: torch.Generator) -> list[LearnerSpec]:
        seed = int(torch.randint(0, 2**62, (1,), generator=g))
        return space.sample(n, seed, unique=False)

    return Distribution(f"space:{ref}", sampler, f"an architecture drawn from the search space `{space.name}` per learner "
                        f"({space.size()} architectures)")


def split_distributions(text: str, *, flag: str = "--dist") -> list[str]:
    """``lambda,xe,mlp(L=3,h=128,act=relu)`` as its distributions: split at the commas *between* them, not at
    those inside a spec's parentheses; empty items are dropped. Unbalanced parentheses are refused, naming them."""
    if not isinstance(text, str):
        raise DistillhubTypeError(f"{flag} must be a string of comma-separated distributions, got "
                                  f"{type(text).__name__}", argument=flag)
    items, depth, start = [], 0, 0
    for i, c in enumerate(text):
        if c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
            if depth < 0:
                raise InvalidSpecError(f"{flag} `{text}`: the `)` at character {i + 1} closes no `(`")
        elif c == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    if depth:
        raise InvalidSpecError(f"{flag} `{text}`: a `(` is never closed; quote a spec with its commas, e.g. "
                               f"{flag} \"mlp(L=3,h=128)\"")
    items.append(text[start:])
    return [item.strip() for item in items if item.strip()]


def get_distribution(name: str) -> Distribution:
    """A registered distribution by name, a search space (``space:mlp``, ``space:my_space.yaml``; see
    :mod:`distillhub.learners.space`), or a fixed architecture from a learner spec string."""
    if not isinstance(name, str):
        raise DistillhubTypeError(f"a distribution is a name (lambda), a spec (mlp(L=2,h=64)) or space:NAME, got "
                                  f"{type(name).__name__}", argument="distribution")
    if not name.strip():
        raise InvalidSpecError(f"the distribution name is empty; name one of {', '.join(DISTRIBUTIONS)}, a spec such "
                               "as mlp(L=2,h=64) or space:NAME")
    if name in DISTRIBUTIONS:
        return DISTRIBUTIONS[name]
    if name.startswith("space:"):
        return space_distribution(name[len("space:"):])
    if "(" in name:
        spec = LearnerSpec.parse(name)
        return Distribution(str(spec), _fixed(spec), f"every learner is {spec}")
    raise UnknownNameError("distribution", name, DISTRIBUTIONS)


def _parse_axis(key: str, text: str) -> list[int]:
    text = text.strip()
    try:
        if ".." in text:
            lo_s, hi_s = text.split("..", 1)
            lo, hi = int(lo_s), int(hi_s)
            if lo > hi:
                raise ValueError
            if key == "L":
                if hi - lo >= MAX_GRID_VALUES:  # checked before the list is built
                    raise InvalidSpecError(f"--arch-grid axis `{key}={text}` has {hi - lo + 1} values; at most "
                                           f"{MAX_GRID_VALUES} per axis")
                return list(range(lo, hi + 1))
            if lo < 1:
                raise ValueError
            values: list[int] = []
            v = lo
            while v <= hi and len(values) <= MAX_GRID_VALUES:
                values.append(v)
                v *= 2
            if len(values) > MAX_GRID_VALUES:
                raise InvalidSpecError(f"--arch-grid axis `{key}={text}` has more than {MAX_GRID_VALUES} values")
            return values
        values = [int(v) for v in text.split(",") if v.strip()]
        if not values:
            raise ValueError
        if len(values) > MAX_GRID_VALUES:
            raise InvalidSpecError(f"--arch-grid axis `{key}` has {len(values)} values; at most {MAX_GRID_VALUES} per axis")
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise InvalidSpecError(f"--arch-grid axis `{key}={text}` repeats {', '.join(map(str, repeated))}; "
                                   "name each value once")
        return values
    except InvalidSpecError:
        raise
    except ValueError:
        raise InvalidSpecError(
            f"malformed --arch-grid axis `{key}={text}`: use a range `lo..hi` (L counts by one, h doubles) or a list `32,48,64`"
        ) from None


def parse_arch_grid(text: str) -> dict[str, list[int]]:
    """Parse ``L=0..5,h=32..256`` (or ``L=1,2;h=32,48,64``) into ``{"L": [...], "h": [...]}``."""
    usage = f"malformed --arch-grid `{text}`: expected e.g. `L=0..5,h=32..256` or `L=1,2,h=32,48,64`"
    grid: dict[str, list[int]] = {}
    for item in re.split(r"[,;]\s*(?=[A-Za-z_]\w*\s*=)", text.strip()):
        m = re.fullmatch(r"\s*([A-Za-z_]\w*)\s*=\s*(.+?)\s*", item)
        if not m:
            raise InvalidSpecError(usage)
        key, value = m.groups()
        if key not in ("L", "h"):
            raise InvalidSpecError(f"{usage} (unknown axis `{key}`; axes are L and h)")
        if key in grid:
            raise InvalidSpecError(f"{usage} (axis `{key}` given twice)")
        grid[key] = _parse_axis(key, value)
    if any(v < 0 for v in grid.get("L", [])) or any(v < 1 for v in grid.get("h", [])):
        raise InvalidSpecError(f"{usage} (L must be >= 0 and h >= 1)")
    return grid


def check_arch_grid(grid: object) -> dict[str, list[int]]:
    """A grid given as a mapping (``{"L": [0, 1], "h": [32, 64]}``) checked as :func:`parse_arch_grid` checks a
    string: axes L and h only, each a non-empty list of distinct integers (L >= 0, h >= 1), at most
    :data:`~distillhub.limits.MAX_GRID_VALUES` of them."""
    if isinstance(grid, str):
        return parse_arch_grid(grid)
    if not isinstance(grid, dict) or not grid:
        raise InvalidSpecError(f"an architecture grid is a string such as `L=0..5,h=32..256` or a mapping "
                               f"{{'L': [0, 1], 'h': [32, 64]}}, got {type(grid).__name__} {grid!r:.60}")
    out: dict[str, list[int]] = {}
    for key, values in grid.items():
        if key not in ("L", "h"):
            raise InvalidSpecError(f"architecture grid: unknown axis `{key!r:.40}`; axes are L and h")
        if isinstance(values, int) and not isinstance(values, bool):
            values = [values]
        if not isinstance(values, (list, tuple)) or not values or any(
                isinstance(v, bool) or not isinstance(v, int) for v in values):
            raise InvalidSpecError(f"architecture grid axis `{key}` must be a non-empty list of integers, got "
                                   f"{values!r:.60}")
        if len(values) > MAX_GRID_VALUES or len(set(values)) != len(values):
            raise InvalidSpecError(f"architecture grid axis `{key}` must hold at most {MAX_GRID_VALUES} distinct values")
        if min(values) < (0 if key == "L" else 1):
            raise InvalidSpecError(f"architecture grid: L must be >= 0 and h >= 1, got {key} = {min(values)}")
        out[key] = [int(v) for v in values]
    return out


def grid_distributions(
    grid: dict[str, list[int]], base: LearnerSpec = LAMBDA, *, paper_rows: bool = False
) -> list[tuple[int, int, Distribution]]:
    """One fixed-architecture distribution per (L, h) cell of ``grid``.

    With ``paper_rows`` the row label ``L`` means L + 1 hidden layers, as the paper's Table 5 counts. A row
    with no hidden layer (``L = 0`` without ``paper_rows``: a single linear layer) has no width, so all its
    cells are one architecture: they share one :class:`Distribution` (evaluated once by
    :func:`~distillhub.evaluate.tables.evaluate_arch_grid`, shown for every ``h``), whose note says so.
    """
    cells = []
    for L in grid.get("L", [base.L]):
        depth = L + 1 if paper_rows else L
        shared: Distribution | None = None
        for h in grid.get("h", [base.h]):
            if depth == 0 and shared is not None:
                cells.append((L, h, shared))
                continue
            spec = base.replace(L=depth, h=h)
            note = ("L=0 is one linear layer with no width: one cell, evaluated once and shown for every h"
                    if depth == 0 and len(grid.get("h", [])) > 1 else "")
            dist = Distribution(str(spec), _fixed(spec), f"every learner is {spec}", note=note)
            if depth == 0:
                shared = dist
            cells.append((L, h, dist))
    return cells
