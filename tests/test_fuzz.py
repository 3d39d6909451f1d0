"""Property-based fuzzing (hypothesis) of everything distillhub reads from a user or a file.

The inputs: card front matter (random YAML trees, fields of every type), safetensors files (valid
ones of random dtypes, shapes and values, and raw headers), legacy pickles (``torch.save`` of dicts of
tensors of any dtype, shape and stride, ints, floats and strings), table definitions, ``--arch-grid``
and learner-spec strings. The property, for each: a valid result, or a ``DistillhubError`` whose
message is one line; never another exception, never a write outside the target folder, never an
allocation above the memory limit. The last is enforced, not trusted: each example runs with
distillhub's limit at 256 MB and the process's address space capped at its current size plus 1 GiB
(Linux), so an allocation that slipped past the estimates fails the example instead of the machine.

A few hundred examples per property by default (deterministic, about half a minute in all); many
more, randomised, with ``-m slow``.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import struct
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from safetensors.torch import load_file

import distillhub as dh
from distillhub.card import parse_card, render_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import evaluate
from distillhub.evaluate.guards import preflight
from distillhub.experiments import dataset_ref, load_experiment, run_experiment
from distillhub.learners.distributions import get_distribution, grid_distributions, parse_arch_grid
from distillhub.learners.spec import LearnerSpec
from distillhub.limits import memory_limit_of
from distillhub.registry.legacy import import_legacy, save_imported

BUNDLED = Path(dh.__file__).parent / "data" / "cartpole-2d-k3"
DEFAULT_EXAMPLES, SLOW_EXAMPLES = 250, 3000
MEMORY_LIMIT = 256 * 2**20
HEADROOM = 1 << 30  # address space an example may add before an allocation fails


def _settings(slow: bool):
    return settings(max_examples=SLOW_EXAMPLES if slow else DEFAULT_EXAMPLES, deadline=None, database=None,
                    derandomize=not slow, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def fuzz(**strategies):
    """``@fuzz(x=strategy)`` on ``def check_NAME(x)`` makes two tests of the property: ``test_NAME``
    (the default run) and ``test_NAME_many`` (marked slow, many more random examples)."""
    def deco(check):
        name = check.__name__.removeprefix("check_")
        module = sys.modules[check.__module__]
        for slow in (False, True):
            test = _settings(slow)(given(**strategies)(_runner(check)))
            test.__name__ = test.__qualname__ = f"test_{name}" + ("_many" if slow else "")
            setattr(module, test.__name__, pytest.mark.slow(test) if slow else test)
        return check

    return deco


def _runner(check):
    def test(**kw):
        check(**kw)

    return test


# ------------------------------------------------------------------------------------------ the property
def _vm_size() -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


@contextlib.contextmanager
def _address_space_cap():
    """The process's soft RLIMIT_AS at its current size + HEADROOM for the block (where Linux allows)."""
    try:
        import resource
    except ImportError:
        yield
        return
    now = _vm_size()
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if now is None:
        yield
        return
    cap = now + HEADROOM if hard == resource.RLIM_INFINITY else min(now + HEADROOM, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@contextlib.contextmanager
def contained(root: Path, *, writes: str | None = None):
    """The block runs in an empty working folder under ``root``, offline, under the memory limit and the
    address-space cap; afterwards nothing under ``root`` changed except inside ``root / writes``."""
    cwd = root / "cwd"
    cwd.mkdir(exist_ok=True)
    before = _files(root)
    old_cwd, old_env = os.getcwd(), {k: os.environ.get(k) for k in ("DISTILLHUB_OFFLINE", "HF_HUB_OFFLINE")}
    os.environ["DISTILLHUB_OFFLINE"] = os.environ["HF_HUB_OFFLINE"] = "1"
    os.chdir(cwd)
    try:
        with memory_limit_of(MEMORY_LIMIT), _address_space_cap(), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        os.chdir(old_cwd)
        for k, v in old_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    after = _files(root)
    new = {p for p in after - before if not (writes and (p == writes or p.startswith(writes + os.sep)))}
    assert not new, f"wrote outside the target folder: {sorted(new)[:5]}"
    assert not any(cwd.iterdir()), f"wrote into the working folder: {sorted(os.listdir(cwd))[:5]}"


def outcome(call):
    """``call()``'s value, or None if it raised a one-line DistillhubError; any other exception fails."""
    try:
        return call()
    except DistillhubError as exc:
        text = str(exc)
        assert text and "\n" not in text, f"{type(exc).__name__} is not one line: {text!r}"
        return None


# ------------------------------------------------------------------------------------------ strategies
SCALARS = (st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.integers(-3, 12)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12)
           | st.sampled_from(["", "sgd", "adam", "mse", "discrete", "continuous", "cartpole-2d", "lambda", "relu",
                              "distillhub/NDCartPole-v0", "CentipedeNoFrameskip-v4", "Hopper-v4", "Hopper-v5",
                              "ale-vector", "gymnasium", "x" * 300]))
NASTY_STRINGS = st.sampled_from(["", " ", "x" * 300, "a/" + "b" * 256, "/dev/zero", "/", ".", "..", "../../etc/passwd",
                                 "a\nb", "\x00", "\x1b[31m", "hf://org/repo", "space:mlp", "~", "cartpole-2d-k3"])
NASTY_INTS = st.sampled_from([0, -1, 1, 2, 3, 10**9, 2**31, 2**63, 2**64, -(2**63)])
YAML_TREES = st.recursive(SCALARS, lambda kids: st.lists(kids, max_size=4)
                          | st.dictionaries(st.text(max_size=8) | st.integers(-2, 5), kids, max_size=4), max_leaves=12)


def _paths(node, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


BASE_META = parse_card((BUNDLED / CARD_FILE).read_text()).meta
META_PATHS = _paths(BASE_META)


@st.composite
def edited(draw, base, paths, extra_keys=()):
    """``base`` with a few fields set to random YAML trees, deleted, or added."""
    meta = copy.deepcopy(base)
    for _ in range(draw(st.integers(0, 4))):
        extra = [(k,) for k in extra_keys]
        path = draw(st.sampled_from(paths) if paths and (not extra or draw(st.integers(0, 3))) else st.sampled_from(extra))
        node = meta
        try:
            for p in path[:-1]:
                node = node[p]
            was = node[path[-1]] if isinstance(node, dict) and path[-1] in node or isinstance(node, list) else None
            if draw(st.booleans()) and isinstance(node, dict):
                node.pop(path[-1], None)
            elif isinstance(was, str) and draw(st.booleans()):  # a string field: the strings that break things
                node[path[-1]] = draw(NASTY_STRINGS | st.text(max_size=12))
            elif isinstance(was, int) and not isinstance(was, bool) and draw(st.booleans()):
                node[path[-1]] = draw(NASTY_INTS)
            else:
                node[path[-1]] = draw(YAML_TREES)
        except (KeyError, IndexError, TypeError):
            continue
    return meta


def _yaml(tree) -> str:
    return yaml.safe_dump(tree, sort_keys=False, allow_unicode=True)


EDITED_CARDS = edited(BASE_META, META_PATHS, ("extra", "sha256")).map(lambda m: f"---\n{_yaml(m)}---\n\nbody\n")
CARD_TEXTS = (EDITED_CARDS | EDITED_CARDS | EDITED_CARDS
              | YAML_TREES.map(lambda t: f"---\n{_yaml(t)}---\n")
              | st.text(max_size=200).map(lambda t: "---\n" + t + "\n---\n")
              | st.sampled_from(["---\na: &x [*x, *x]\nb: *x\n---\n", "---\n- [[[[[]]]]]\n---\n", "", "---",
                                 "---\n!!python/object:os.system [echo]\n---\n", "---\nk: 1e999\n---\n"]))

DTYPES = [torch.float32, torch.float16, torch.bfloat16, torch.float64, torch.int64, torch.int32, torch.int8,
          torch.uint8, torch.bool, torch.complex64]
VALUES = st.sampled_from([0.0, 1.0, -1.0, 0.5, 1e-30, 1e30, -3e38, 3e38, float("nan"), float("inf"), -float("inf")])


@st.composite
def tensors(draw, *, like=None, strided=True):
    """A tensor of a random dtype, shape and values, sometimes an expanded (stride-0), transposed or
    stepped view; ``like`` biases the shape towards a plausible one."""
    shape = draw(st.sampled_from([like]) if like is not None and draw(st.booleans())
                 else st.lists(st.integers(0, 9), min_size=0, max_size=3))
    dtype = draw(st.sampled_from(DTYPES[:1] * 6 + DTYPES))
    n = math.prod(shape)
    base = np.array(draw(st.lists(VALUES, min_size=n, max_size=n)) if n <= 64 else [0.5] * n, dtype=np.float64)
    t = torch.from_numpy(base.reshape(shape))
    with np.errstate(all="ignore"):
        t = t.to(dtype) if dtype not in (torch.int64, torch.int32, torch.int8, torch.uint8, torch.bool) \
            else torch.from_numpy(np.nan_to_num(base, nan=0, posinf=1, neginf=-1).clip(-100, 100).reshape(shape)).to(dtype)
    if strided and t.dim() >= 1:
        view = draw(st.sampled_from(["none", "expand", "transpose", "step"]))
        if view == "expand" and t.numel() >= 1:
            sizes = draw(st.lists(st.sampled_from([1, 3, 8, 10**3, 10**6, 10**9, 10**12]), min_size=1, max_size=3))
            sizes = sizes if math.prod(sizes) < 2**60 else sizes[:1]  # what torch can index at all
            t = t.reshape(-1)[:1].reshape([1] * len(sizes)).expand(*sizes)
        elif view == "transpose" and t.dim() >= 2:
            t = t.transpose(0, 1)
        elif view == "step":
            t = t[::2]
    return t


LEGACY_KEYS = ["x", "y", "inner_lr", "distiller.x", "distiller.y_mean", "distiller.y_logstd", "distiller.inner_lr",
               "0.weight", "convs.2.bias", "other"]


def _plausible_legacy(kind: str) -> dict:
    """A file that imports: the authors' cart-pole layout (k = 3, 2-D) or a MuJoCo checkpoint (Hopper)."""
    g = torch.Generator().manual_seed(0)
    if kind == "cartpole":
        return {"x": torch.randn(3, 8, generator=g), "y": torch.randn(3, 4, generator=g), "inner_lr": torch.tensor(0.5)}
    if kind == "atari":  # Centipede (18 actions), k = 2
        return {"x": torch.rand(2, 4, 84, 84, generator=g), "y": torch.randn(2, 18, generator=g),
                "inner_lr": torch.tensor(0.3)}
    return {"distiller": {"x": torch.randn(3, 11, generator=g), "y_mean": torch.randn(3, 3, generator=g),
                          "y_logstd": torch.zeros(3), "inner_lr": torch.tensor(0.02)}}


@st.composite
def legacy_dicts(draw):
    """A plausible file with 0 to 3 of its entries replaced (a tensor of another dtype, shape, stride or
    value; an int, float, string or dict), removed, or joined by others."""
    out = _plausible_legacy(draw(st.sampled_from(["cartpole", "cartpole", "mujoco", "mujoco", "atari"])))
    flat = out.get("distiller", out)
    likes = {"x": [3, 8], "y": [3, 4], "inner_lr": [], "y_mean": [3, 3], "y_logstd": [3]}
    for _ in range(draw(st.integers(0, 3))):
        k = draw(st.sampled_from(sorted(flat) + LEGACY_KEYS) | st.text(max_size=6))
        kind = draw(st.sampled_from(["tensor"] * 6 + ["drop", "int", "float", "str", "dict"]))
        if kind == "tensor":
            flat[k] = draw(tensors(like=likes.get(k)))
        elif kind == "drop":
            flat.pop(k, None)
        elif kind == "int":
            flat[k] = draw(st.integers(-(2**40), 2**40))
        elif kind == "float":
            flat[k] = draw(st.floats(allow_nan=True))
        elif kind == "str":
            flat[k] = draw(st.text(max_size=10))
        else:
            flat[k] = {"x": draw(tensors(like=[3, 8])), "inner_lr": draw(tensors(like=[]))}
    return out


TABLE_BASES = [
    {"kind": "table", "title": "t", "datasets": [{"source": "cartpole-2d-k3"}], "distributions": ["lambda"],
     "n_learners": 1, "n_episodes": 1},
    {"kind": "arch-grid", "title": "t", "datasets": [{"label": "a", "source": "cartpole-1d-k2"}], "grid": "L=0..1,h=8",
     "n_learners": 1, "n_episodes": 1},
    {"kind": "random-agent", "title": "t", "tasks": ["cartpole-1d"], "n_learners": 1, "n_episodes": 1},
    {"kind": "comparison", "title": "t", "rows": [{"label": "a", "cells": {"c": {"paper": {"mean": 1.0}}}}],
     "columns": ["c"]},
    {"kind": "cost", "title": "t", "runs": [{"label": "a", "run": "missing-run"}]},
]
TABLE_FIELDS = ["kind", "title", "datasets", "distributions", "tasks", "grid", "learner", "paper_rows", "n_learners",
                "n_episodes", "seed", "notes", "obs_norm", "random_agent", "rows", "columns", "runs", "within", "mirror"]
EDITED_TABLES = st.sampled_from(TABLE_BASES[:1] * 3 + TABLE_BASES).flatmap(
    lambda b: edited(b, _paths(b), TABLE_FIELDS)).map(_yaml)
STRUCTURED_TABLES = st.fixed_dictionaries(
    {"kind": st.sampled_from(["table", "table", "arch-grid"]), "title": st.just("t"),
     "datasets": st.lists(st.fixed_dictionaries({"source": NASTY_STRINGS | st.sampled_from(["cartpole-1d-k2"])},
                                                optional={"label": st.text(max_size=5)}), min_size=1, max_size=2),
     "distributions": st.lists(st.sampled_from(["lambda", "random-L", "mlp(h=1000000000)", "xe-1"]), max_size=2),
     "grid": st.sampled_from(["h=8", "L=0..2", "h=1000000000", "L=0,1,h=8"]),
     "n_learners": NASTY_INTS | st.integers(1, 3), "n_episodes": NASTY_INTS | st.integers(1, 3)}).map(_yaml)
TABLE_TEXTS = (EDITED_TABLES | EDITED_TABLES | STRUCTURED_TABLES | STRUCTURED_TABLES | YAML_TREES.map(_yaml) | st.text(max_size=120)
    | st.sampled_from(["n_learners: 10000000000\nkind: table\n", "kind: table\ntitle: [\n"]))

GRID_VALUE = st.one_of(st.integers(-3, 300).map(str), st.sampled_from(["1000000000", "10" * 30, "", "x", "1.5", "0"]))
GRID_AXIS = st.one_of(
    st.tuples(GRID_VALUE, GRID_VALUE).map(lambda ab: f"{ab[0]}..{ab[1]}"),
    st.lists(GRID_VALUE, min_size=1, max_size=4).map(",".join))
GRID_TEXTS = (st.lists(st.tuples(st.sampled_from(["L", "h", "L", "h", "k", " h "]), GRID_AXIS,
                                st.sampled_from([",", ";", ", "])), max_size=3)
              .map(lambda items: "".join(f"{sep if i else ''}{k}={v}" for i, (k, v, sep) in enumerate(items)))
              | st.text(alphabet="Lh=.,;0123456789 -", max_size=30) | st.text(max_size=20))

SPEC_VALUE = st.one_of(st.integers(-2, 10).map(str), st.sampled_from(
    ["1000000000", "10" * 25, "tanh", "relu", "linear", "elu", "bogus", "orthogonal", "xavier", "kaiming", "default",
     "1e30", "1e-30", "nan", "inf", "-1", "0.5", "", "1_0"]))
SPEC_TEXTS = (st.tuples(st.sampled_from(["mlp", "mlp", "nature_cnn", "cnn", ""]),
                        st.lists(st.tuples(st.sampled_from(["L", "h", "act", "init", "gain", "out_gain", "family", "x"]),
                                           SPEC_VALUE), max_size=4))
              .map(lambda t: f"{t[0]}({','.join(f'{k}={v}' for k, v in t[1])})")
              | st.sampled_from(["lambda", "ortho-1", "xe", "xe-1", "random-h", "random-L", "lamda", "", "(", "mlp(",
                                 "mlp(L=2,,h=3)", "mlp(L)", "space:nothing"])
              | st.text(max_size=25))


# ------------------------------------------------------------------------------------------ properties
@fuzz(text=CARD_TEXTS, keep_sha=st.booleans())
def check_card_front_matter(text, keep_sha):
    """A dataset folder whose card's front matter is edited at random: it loads, or one line."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        folder = root / "ds"
        folder.mkdir()
        (folder / TENSORS_FILE).write_bytes((BUNDLED / TENSORS_FILE).read_bytes())
        if not keep_sha:
            text = text.replace(f"sha256: {BASE_META['sha256']}\n", "")
        (folder / CARD_FILE).write_text(text, encoding="utf-8")
        with contained(root):
            card = outcome(lambda: parse_card(text, source="card"))
            ds = outcome(lambda: Dataset.load(folder))
            if ds is not None:
                assert card is not None and ds.k == ds.x.shape[0]
                outcome(lambda: render_card(ds.card))


HEADER_DTYPES = st.sampled_from(["F32", "F32", "F64", "F16", "BF16", "I64", "I8", "U8", "BOOL", "F8_E4M3", "Q", ""])
SHAPES = st.lists(st.integers(-2, 10) | st.sampled_from([2**31, 2**62, 2**64 + 1]), max_size=4)


@st.composite
def raw_safetensors(draw) -> bytes:
    header = {}
    for key in draw(st.lists(st.sampled_from(["x", "y", "inner_lr", "y_logstd", "encoder.conv0.weight", "z"]),
                             max_size=4, unique=True)):
        header[key] = {"dtype": draw(HEADER_DTYPES), "shape": draw(SHAPES),
                       "data_offsets": draw(st.lists(st.integers(-1, 300) | st.just(2**64), min_size=2, max_size=2))}
    if draw(st.booleans()):
        header["__metadata__"] = draw(st.dictionaries(st.text(max_size=4), st.text(max_size=4) | st.integers(), max_size=2))
    blob = json.dumps(header).encode() + b" " * draw(st.integers(0, 8))
    n = draw(st.sampled_from([len(blob), len(blob), len(blob) + 3, 0, 2**40, 2**63]))
    data = draw(st.binary(max_size=300))
    return struct.pack("<Q", n) + blob + data


BUNDLED_TENSORS = load_file(str(BUNDLED / TENSORS_FILE))


@st.composite
def valid_safetensors(draw) -> bytes:
    """The bundled dataset's tensors with 0 to 3 of them replaced (any dtype, shape and values),
    removed, or joined by others, saved by safetensors itself."""
    from safetensors.torch import save

    out = dict(BUNDLED_TENSORS)
    likes = {"x": [3, 8], "y": [3, 4], "inner_lr": [], "y_logstd": [1, 4], "obs_mean": [8]}
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        k = draw(st.sampled_from(["x", "y", "inner_lr", "y_logstd", "obs_mean", "encoder.conv0.weight", "junk"]))
        if draw(st.integers(0, 4)) == 0:
            out.pop(k, None)
            continue
        t = draw(tensors(like=likes.get(k), strided=False))
        out[k] = t if t.dtype != torch.complex64 else t.real.contiguous()
    return save(out)


@fuzz(blob=raw_safetensors() | valid_safetensors())
def check_safetensors_file(blob):
    """A dataset folder with a valid card (no sha256, so the loader reads the file) and a random
    safetensors file: it loads, or one line."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        folder = root / "ds"
        folder.mkdir()
        meta = {k: v for k, v in BASE_META.items() if k != "sha256"}
        (folder / CARD_FILE).write_text(f"---\n{_yaml(meta)}---\n")
        (folder / TENSORS_FILE).write_bytes(blob)
        with contained(root):
            ds = outcome(lambda: Dataset.load(folder))
            if ds is not None:
                assert ds.x.dtype == torch.float32 and torch.isfinite(ds.x).all()


@st.composite
def encoder_files(draw):
    """The authors' encoder layout (alpha_a's conv0, or conv0 and conv1), sometimes with an entry replaced."""
    enc = {"0.weight": torch.zeros(32, 4, 8, 8), "0.bias": torch.zeros(32)}
    if draw(st.booleans()):
        enc.update({"convs.2.weight": torch.zeros(64, 32, 4, 4), "convs.2.bias": torch.zeros(64)})
    if draw(st.booleans()):
        enc[draw(st.sampled_from([*enc, "4.weight", "x", "9.bias"]))] = draw(tensors(like=[32]))
    return enc


@fuzz(obj=legacy_dicts(), task=st.sampled_from([None, None, "cartpole-2d", "cartpole-1d", "hopper", "centipede"]),
      k=st.sampled_from([None, None, 3, 2]), encoder=st.none() | encoder_files())
def check_legacy_pickle(obj, task, k, encoder):
    """``torch.save`` of a random dict (and of an encoder file), imported, and when it imports, saved to
    a new folder: a dataset there and nowhere else, or one line."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        torch.save(obj, root / "file.pt")
        if encoder is not None:
            torch.save(encoder, root / "enc.pt")
        with contained(root, writes="out"):
            ds = outcome(lambda: import_legacy(root / "file.pt", task=task, k=k,
                                               encoder=None if encoder is None else root / "enc.pt"))
            if ds is not None:
                assert ds.k <= 65_536 and torch.isfinite(ds.x).all()
                saved = outcome(lambda: save_imported(ds, root / "out"))
                if saved is not None:
                    back = Dataset.load(saved)
                    assert back.k == ds.k and back.card.meta["encoder"]["level"] == ds.card.meta["encoder"]["level"]


@fuzz(text=TABLE_TEXTS, raw=st.sampled_from([False] * 5 + [True]))
def check_table_definition(text, raw):
    """A random table definition (edited from a valid one, or arbitrary YAML, text or bytes): it loads,
    or one line; one that loads passes every cell's checks, and small ones run."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        path = root / "exp.yaml"
        if raw:
            path.write_bytes(text.encode("utf-8", "surrogatepass")[:64] + b"\xff\xfe")
        else:
            path.write_text(text, encoding="utf-8")
        with contained(root, writes="results"):
            exp = outcome(lambda: load_experiment(path))
            if exp is None:
                return
            if exp.kind in ("table", "arch-grid"):  # each dataset loads (offline) and each cell passes its checks
                cells = [exp.distributions] if exp.kind == "table" else [
                    [d for *_, d in grid_distributions(parse_arch_grid(exp.grid))]]
                for entry in exp.datasets[:2]:
                    ds = outcome(lambda entry=entry: dataset_ref(exp, entry))
                    for dist in (cells[0][:16] if ds is not None else []):
                        outcome(lambda dist=dist, ds=ds: preflight(
                            ds, get_distribution(dist) if isinstance(dist, str) else dist,
                            n_learners=exp.n_learners, n_episodes=exp.n_episodes, seed=exp.seed))
            if _small_cartpole(exp):  # runs in a moment
                outcome(lambda: run_experiment(exp))


def _small_cartpole(exp) -> bool:
    if exp.kind not in ("table", "arch-grid", "random-agent") or exp.n_learners * exp.n_episodes > 2:
        return False
    if not all(e["source"] in ("cartpole-1d-k2", "cartpole-2d-k3") for e in exp.datasets):
        return False
    if not all(t in ("cartpole-1d", "cartpole-2d") for t in exp.tasks) or len(exp.distributions) > 2:
        return False
    return exp.kind != "arch-grid" or len(grid_distributions(parse_arch_grid(exp.grid))) <= 2


@fuzz(text=GRID_TEXTS)
def check_arch_grid(text):
    """``--arch-grid TEXT``: a grid of at most 1024 values per axis, or one line; a small grid passes
    every cell's checks (the memory estimate refuses the huge ones)."""
    with tempfile.TemporaryDirectory() as tmp, contained(Path(tmp)):
        grid = outcome(lambda: parse_arch_grid(text))
        if grid is None:
            return
        assert all(len(v) <= 1024 and len(set(v)) == len(v) for v in grid.values())
        assert all(v >= 0 for v in grid.get("L", [])) and all(v >= 1 for v in grid.get("h", []))
        cells = outcome(lambda: grid_distributions(grid))
        if cells is not None and len(cells) <= 16:
            ds = _bundled()
            for _, _, dist in cells:
                outcome(lambda dist=dist: preflight(ds, dist, n_learners=2, n_episodes=2))


@fuzz(text=SPEC_TEXTS)
def check_learner_spec(text):
    """A learner spec or distribution name: a distribution (a spec round-trips through its string), or
    one line; a small one is sampled, trained one step on the bundled dataset and scored."""
    with tempfile.TemporaryDirectory() as tmp, contained(Path(tmp)):
        dist = outcome(lambda: get_distribution(text))
        if dist is None:
            return
        if "(" in text and not text.startswith("space:"):
            spec = LearnerSpec.parse(text)
            assert LearnerSpec.parse(str(spec)) == spec
        ds = _bundled()
        if outcome(lambda: preflight(ds, dist, n_learners=2, n_episodes=2) or True) is None:
            return  # refused, in one line (a learner too large for the memory limit, a CNN on cart-pole)
        specs = dist.sample(2, torch.Generator().manual_seed(0))
        assume(all(s.L <= 6 and s.h <= 256 for s in specs))
        res = outcome(lambda: evaluate(ds, dist, n_learners=2, n_episodes=2, max_steps=20))
        if res is not None:
            row = res.row()
            assert (np.isfinite(res.scores) | np.isnan(res.scores)).all()
            assert not math.isnan(row["mean"]) or "not finite" in row["note"]


_CACHE: dict[str, Dataset] = {}


def _bundled() -> Dataset:
    if "ds" not in _CACHE:
        _CACHE["ds"] = Dataset.load(BUNDLED)
    return _CACHE["ds"]
