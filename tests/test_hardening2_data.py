"""Hardening, round 2 (issue 37), the data side: every parser bounded by design (class 1), the allocations of
loading a dataset or a search space seen by the memory estimate (class 2), and the values a card or a file
may not hold (class 6).

Each class is held by a property (hypothesis, in the default run): random nesting depths and sizes for
every parser (each read finishes within a time bound, with a result or one distillhub error line, never a
``RecursionError``); random inner learning rates through every way a dataset is made; random mutations of
a card's task and learner fields; random search-space bounds against the memory limit.
"""

from __future__ import annotations

import contextvars
import math
import shutil
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from safetensors.torch import save_file

import distillhub as dh
from distillhub.card import parse_card, render_card
from distillhub.cli import main
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset, sha256_file
from distillhub.errors import DistillhubError, InvalidDatasetError, InvalidSpecError, MemoryLimitError
from distillhub.experiments import load_experiment
from distillhub.families.cartpole import cartpole_task
from distillhub.learners.space import SearchSpace, load_space
from distillhub.limits import MAX_DEPTH, MAX_INNER_LR, MAX_TEXT_BYTES, memory_limit_of
from distillhub.registry import cache
from distillhub.registry.index import read_index_card
from distillhub.registry.legacy import import_legacy
from distillhub.safeload import load_json, load_yaml

BUNDLED = Path(dh.__file__).parent / "data" / "cartpole-2d-k3"
ATARI = Path(dh.__file__).parent / "data" / "spaceinvaders-k10-l4"
TIME_BOUND_S = 10.0
FAST = settings(max_examples=30, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _bounded(fn, *args, seconds: float = TIME_BOUND_S, **kwargs) -> tuple[Any, BaseException | None]:
    """``fn(*args, **kwargs)`` in a thread that must finish within ``seconds``: (result, exception raised)."""
    box: dict[str, Any] = {}
    context = contextvars.copy_context()  # the memory limit set around the call holds in the thread too

    def run() -> None:
        try:
            box["result"] = context.run(fn, *args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - reported to the test, which judges it
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t0 = time.monotonic()
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"{getattr(fn, '__name__', fn)} did not finish within {seconds} s"
    box["seconds"] = time.monotonic() - t0
    return box.get("result"), box.get("error")


def _one_line_distillhub_error(exc: BaseException | None) -> None:
    """``exc`` is None or a distillhub error of one line (a RecursionError, a KeyError, a TypeError is a bug)."""
    if exc is None:
        return
    assert isinstance(exc, DistillhubError), f"{type(exc).__name__}: {str(exc)[:300]}"
    assert "\n" not in str(exc) and len(str(exc)) <= 2100, str(exc)[:300]


# ------------------------------------------------------------------------------------ class 1: documents
def _nested(kind: str, depth: int) -> str:
    """A YAML value nested ``depth`` levels deep, written as ``kind`` (flow lists, flow maps, block mappings,
    block lists, or aliases of aliases)."""
    if kind == "flow-list":
        return "[" * depth + "1" + "]" * depth
    if kind == "flow-map":
        return "{a: " * depth + "1" + "}" * depth
    if kind == "block-map":
        return "".join("  " * i + f"k{i}:\n" for i in range(depth)) + "  " * depth + "1"
    if kind == "block-list":
        return "".join("  " * i + "-\n" for i in range(depth)) + "  " * depth + "1"
    levels = max(1, depth // 8)  # aliases: each anchor wraps the previous one 8 lists deeper
    lines = ["a0: &a0 1"] + [f"a{i}: &a{i} " + "[" * 8 + f"*a{i - 1}" + "]" * 8 for i in range(1, levels + 1)]
    return "\n".join(lines)


DOC_KINDS = ("flow-list", "flow-map", "block-map", "block-list", "aliases")
documents = st.builds(lambda kind, depth, pad: (kind, depth, pad), st.sampled_from(DOC_KINDS),
                      st.one_of(st.integers(1, 80), st.integers(80, 30_000)),
                      st.sampled_from([0, 0, 1000, MAX_TEXT_BYTES + 10]))


def _document(kind: str, depth: int, pad: int) -> str:
    if kind.startswith("block"):  # indentation grows with depth: 1,500 levels are already past the size bound
        depth = min(depth, 1500)
    body = _nested(kind, depth)
    if kind in ("block-map", "block-list", "aliases"):
        text = f"deep:\n{_indent(body)}" if kind != "aliases" else body
    else:
        text = f"deep: {body}"
    return text + ("\n" + "# " + "x" * pad if pad else "")


def _indent(text: str) -> str:
    return "\n".join("  " + line for line in text.splitlines())


def _card_text(front: str) -> str:
    good = (BUNDLED / CARD_FILE).read_text()
    return good.replace("\n---\n", f"\n{front}\n---\n", 1)


@FAST
@given(doc=documents)
def test_every_parser_is_bounded_in_depth_and_size(tmp_path_factory, doc):
    """Random nesting depths (to 30,000) and sizes (to past 1 MiB) through each parser of user input: the
    card's front matter, an artifact folder, an index card, a search space, an experiment definition, a
    cache entry's record, and the plain YAML and JSON readers. Each finishes within the time bound with a
    value or one distillhub error line."""
    kind, depth, pad = doc
    if kind.startswith("block"):
        depth = min(depth, 1500)
    text = _document(kind, depth, pad)
    tmp = tmp_path_factory.mktemp("doc")
    too_big = len(text.encode()) > MAX_TEXT_BYTES
    too_deep = depth + 1 > MAX_DEPTH

    _, exc = _bounded(load_yaml, text, where="doc")
    _one_line_distillhub_error(exc)
    if too_big or too_deep:
        assert exc is not None, (kind, depth, pad)
    json_text = "[" * depth + "1" + "]" * depth + " " * pad
    _, exc = _bounded(load_json, json_text, where="doc")
    _one_line_distillhub_error(exc)
    assert (exc is not None) == (depth > MAX_DEPTH or len(json_text) > MAX_TEXT_BYTES)

    card = _card_text(text)
    _, exc = _bounded(parse_card, card, source="card")
    _one_line_distillhub_error(exc)
    folder = tmp / "ds"
    shutil.copytree(BUNDLED, folder)
    (folder / CARD_FILE).write_text(card)
    _, exc = _bounded(Dataset.load, folder)
    _one_line_distillhub_error(exc)
    if too_big or too_deep:
        assert isinstance(exc, InvalidDatasetError)

    index = tmp / "index" / "distillhub"
    index.mkdir(parents=True)
    (index / "x.md").write_text(card.replace("name: cartpole-2d-k3", "name: distillhub/x"))
    _, exc = _bounded(read_index_card, index / "x.md", index.parent)
    _one_line_distillhub_error(exc)

    (tmp / "space.yaml").write_text(f"L: [1, 2]\n{text}\n")
    _, exc = _bounded(load_space, tmp / "space.yaml")
    _one_line_distillhub_error(exc)
    assert isinstance(exc, InvalidSpecError)  # `deep` is no field of a space, or the text is refused earlier

    (tmp / "table.yaml").write_text(f"kind: table\ntitle: t\n{text}\n")
    _, exc = _bounded(load_experiment, tmp / "table.yaml")
    _one_line_distillhub_error(exc)
    assert exc is not None

    (folder / cache.META_FILE).write_text(json_text)
    meta, exc = _bounded(cache.read_meta, folder)
    assert exc is None and isinstance(meta, dict)  # a record is informative: unreadable means none


def test_a_20000_deep_card_gives_one_line_from_every_command(tmp_path, monkeypatch, capsys):
    """`eval DIR`, `show` and `list` with a hostile DISTILLHUB_INDEX, `push DIR`: one line, exit 2, no traceback
    (they gave a RecursionError and ~3,000 traceback lines)."""
    deep = "[" * 20_000 + "]" * 20_000
    folder = tmp_path / "ds"
    shutil.copytree(BUNDLED, folder)
    (folder / CARD_FILE).write_text(f"---\nx: {deep}\n---\n")
    index = tmp_path / "index"
    (index / "distillhub").mkdir(parents=True)
    (index / "distillhub/deep.md").write_text(f"---\nx: {deep}\n---\n")
    for argv in (["eval", str(folder), "--agents", "1", "--episodes", "1", "--no-progress"],
                 ["show", str(folder), "--plot", "-o", str(tmp_path / "p.png")],
                 ["push", str(folder), "--to", "hf://org/repo"]):
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2 and "nested more than" in err and len(err.strip().splitlines()) == 1, (argv, err[-500:])
    monkeypatch.setenv("DISTILLHUB_INDEX", str(index))
    rc = main(["show", "distillhub/deep"])
    err = capsys.readouterr().err
    assert rc == 2 and "nested more than" in err and "Traceback" not in err, err[-500:]
    assert main(["list"]) == 0
    capsys.readouterr()


def test_a_20_mb_front_matter_is_refused_at_once(tmp_path):
    front = "x: [" + ", ".join(["1"] * 7_000_000) + "]"
    text = f"---\n{front}\n---\n"
    t0 = time.monotonic()
    with pytest.raises(InvalidDatasetError, match="larger than any dataset card"):
        parse_card(text, source="big")
    folder = tmp_path / "ds"
    shutil.copytree(BUNDLED, folder)
    (folder / CARD_FILE).write_text(text)
    with pytest.raises(InvalidDatasetError, match="larger than any dataset card"):
        Dataset.load(folder)
    assert time.monotonic() - t0 < 2.0


def test_a_fifo_card_or_space_is_named_not_read(tmp_path):
    import os

    folder = tmp_path / "ds"
    shutil.copytree(BUNDLED, folder)
    (folder / CARD_FILE).unlink()
    os.mkfifo(folder / CARD_FILE)
    os.mkfifo(tmp_path / "space.yaml")
    _, exc = _bounded(Dataset.load, folder)
    assert isinstance(exc, InvalidDatasetError) and "FIFO" in str(exc)
    _, exc = _bounded(load_space, tmp_path / "space.yaml")
    assert isinstance(exc, InvalidSpecError) and "FIFO" in str(exc)


# ------------------------------------------------------------------------------------ class 2: memory
def test_a_wide_legacy_file_is_refused_before_torch_reads_it(tmp_path, monkeypatch):
    """A 400,000-wide x: the file's size (and for a zip its members' declared sizes) meets the limit before
    ``torch.load`` allocates anything."""
    path = tmp_path / "wide.pt"
    torch.save({"x": torch.zeros(3, 400_000), "y": torch.zeros(3, 200_000), "inner_lr": torch.tensor(0.1)}, path)
    loaded: list[str] = []
    real = torch.load
    monkeypatch.setattr(torch, "load", lambda *a, **k: loaded.append("called") or real(*a, **k))
    with memory_limit_of("1MB"), pytest.raises(MemoryLimitError, match="--memory-limit"):
        import_legacy(path)
    assert loaded == []
    with zipfile.ZipFile(path) as zf:
        assert sum(i.file_size for i in zf.infolist()) > 7e6


def test_a_wide_safetensors_file_is_refused_from_its_header(tmp_path):
    """The card and the header agree on a 400,000-wide x (a 100,000-d cart-pole): the declared tensors are
    checked against the limit before any is read."""
    task = cartpole_task(100_000)
    ds = Dataset.from_tensors(torch.zeros(3, 400_000), torch.zeros(3, 200_000), 0.1, task, name="wide",
                              provenance={"kind": "test"})
    folder = ds.save(tmp_path / "wide")
    with memory_limit_of("10MB"), pytest.raises(MemoryLimitError, match="loading .* `x` of shape \\[3, 400000\\]"):
        Dataset.load(folder)
    assert Dataset.load(folder).x.shape == (3, 400_000)  # within the default limit it loads


@FAST
@given(L=st.one_of(st.integers(0, 6), st.integers(0, 10**12)), h=st.one_of(st.integers(1, 512), st.integers(1, 10**13)))
def test_a_space_is_sized_before_any_learner_is_built(L, h):
    """Random high bounds of L and h: the space is refused by the memory estimate, or its largest learner fits
    the limit; its size is counted without building a range of depths."""
    data = {"L": {"low": 0, "high": L}, "h": {"low": 1, "high": h}}
    with memory_limit_of("256MB"):
        space, exc = _bounded(SearchSpace.from_dict, data, seconds=5)
    _one_line_distillhub_error(exc)
    if exc is None:
        spec = space.largest()
        params = spec.h + spec.h + (spec.L - 1) * (spec.h * spec.h + spec.h) + spec.h + 1 if spec.L else 2
        assert 8 * params <= 256e6
        _, exc = _bounded(space.size, seconds=2)
        assert exc is None
    else:
        assert isinstance(exc, MemoryLimitError) and "lower the high bounds" in str(exc)


def test_the_issue_s_space_is_refused(tmp_path):
    (tmp_path / "space.yaml").write_text("L: {low: 1, high: 2}\nh: {low: 1, high: 1000000000000}\n")
    with pytest.raises(MemoryLimitError, match="largest learner mlp"):
        load_space(tmp_path / "space.yaml")
    (tmp_path / "float.yaml").write_text("h: {low: 1, high: 1e12}\n")
    with pytest.raises(InvalidSpecError, match="`1e12` is text to YAML .* an integer"):
        load_space(tmp_path / "float.yaml")


# ------------------------------------------------------------------------------------ class 6: values
lrs = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**6), st.booleans(),
                st.sampled_from([0.0, -0.0, 1e-30, MAX_INNER_LR, MAX_INNER_LR * 1.0001, 1e30]))


@settings(FAST, max_examples=20)
@given(lr=lrs, as_tensor=st.sampled_from(["python", "float32", "float64", "bool", "int"]))
def test_an_inner_lr_is_positive_finite_and_bounded_everywhere(tmp_path_factory, lr, as_tensor):
    """Random inner learning rates through Dataset.from_tensors, an artifact's tensor and card, and a legacy
    file: accepted exactly when a real number in (0, MAX_INNER_LR]; else an InvalidDatasetError."""
    if as_tensor == "python":
        value: Any = lr
    elif as_tensor == "bool":
        value = torch.tensor(bool(lr))
    elif as_tensor == "int":
        value = torch.tensor(int(lr) if math.isfinite(lr) and abs(lr) < 2**62 else 0)
    else:
        value = torch.tensor(float(lr), dtype=getattr(torch, as_tensor))
    real = None if isinstance(value, bool) or (isinstance(value, torch.Tensor) and value.dtype == torch.bool) \
        else float(value)
    f32 = None if real is None else float(torch.tensor(real, dtype=torch.float32))
    ok = f32 is not None and math.isfinite(f32) and 0 < f32 <= MAX_INNER_LR
    task = cartpole_task(2)
    try:
        ds = Dataset.from_tensors(torch.zeros(3, 8), torch.zeros(3, 4), value, task, name="t", provenance={"kind": "t"})
    except InvalidDatasetError as exc:
        assert not ok, exc
        assert "inner_lr" in str(exc) or "inner lr" in str(exc)
    else:
        assert ok and 0 < float(ds.inner_lr) <= MAX_INNER_LR
    tmp = tmp_path_factory.mktemp("lr")
    if isinstance(value, torch.Tensor):  # a legacy file holding it
        torch.save({"x": torch.zeros(3, 8), "y": torch.zeros(3, 4), "inner_lr": value}, tmp / "f.pt")
        _, exc = _bounded(import_legacy, tmp / "f.pt")
        _one_line_distillhub_error(exc)
        assert (exc is None) == ok, exc
    if f32 is not None and not isinstance(lr, bool):  # an artifact whose tensor and card say it
        folder = tmp / "ds"
        shutil.copytree(BUNDLED, folder)
        tensors = {"x": torch.zeros(3, 8), "y": torch.zeros(3, 4), "inner_lr": torch.tensor(f32)}
        save_file(tensors, str(folder / TENSORS_FILE))
        card = parse_card((folder / CARD_FILE).read_text(), validate=False)
        card.meta["sha256"] = sha256_file(folder / TENSORS_FILE)
        card.meta["inner_optimizer"]["lr"] = f32 if math.isfinite(f32) else 1.0
        (folder / CARD_FILE).write_text(render_card(card))
        _, exc = _bounded(Dataset.load, folder)
        _one_line_distillhub_error(exc)
        assert (exc is None) == ok, exc


def test_a_boolean_inner_lr_in_a_card_is_refused(tmp_path):
    folder = tmp_path / "ds"
    shutil.copytree(BUNDLED, folder)
    text = (folder / CARD_FILE).read_text()
    lr = parse_card(text).meta["inner_optimizer"]["lr"]
    (folder / CARD_FILE).write_text(text.replace(f"lr: {lr}", "lr: true", 1))
    with pytest.raises(InvalidDatasetError, match="inner_optimizer.lr"):
        Dataset.load(folder)


def _mutated(meta: dict[str, Any], where: str, value: Any) -> None:
    if where == "type":
        meta["task"]["action_space"]["type"] = value
    elif where == "n":
        meta["task"]["action_space"]["n"] = value
    elif where == "kwargs":
        meta["task"]["env_kwargs"] = value
    elif where == "distribution":
        meta["learner"]["distribution"] = value
    else:
        meta["learner"]["spec"] = value


mutations = st.one_of(
    st.tuples(st.just("type"), st.sampled_from(["discrete", "continuous"])),
    st.tuples(st.just("n"), st.integers(1, 6)),
    st.tuples(st.just("kwargs"), st.sampled_from([{"dims": 2}, {"dims": 2, "gravity": 20.0}, {"dims": 2, "pipeline": "x"},
                                                 None, {}])),
    st.tuples(st.just("distribution"), st.sampled_from(["lambda", "xe", "random-h", "alpha_a", "lamda", "space:mlp",
                                                        "mlp(L=1,h=8)", "nature_cnn()", "bogus(x)", "mlp(L=two)"])),
    st.tuples(st.just("spec"), st.sampled_from(["mlp(L=2,h=64,act=tanh,init=orthogonal)", "nature_cnn()", "mlp(L=x)",
                                                "a description of the learners", None])),
)
_VALID = {("type", "discrete"), ("n", 4), ("kwargs", "{'dims': 2}"),
          ("distribution", "lambda"), ("distribution", "xe"), ("distribution", "random-h"),
          ("distribution", "space:mlp"), ("distribution", "mlp(L=1,h=8)"),
          ("spec", "mlp(L=2,h=64,act=tanh,init=orthogonal)"), ("spec", "a description of the learners"), ("spec", None)}


@FAST
@given(mutation=mutations)
def test_a_card_s_task_and_learner_are_checked_against_the_task(tmp_path_factory, mutation):
    """Random changes of a 2-D cart-pole card's action space, env kwargs, learner distribution and spec: the
    dataset loads exactly when the card still describes the task (4 discrete actions, dims 2 and nothing the
    environment would ignore, a distribution distillhub can sample, an MLP spec); else one line naming the field."""
    where, value = mutation
    folder = tmp_path_factory.mktemp("card") / "ds"
    shutil.copytree(BUNDLED, folder)
    card = parse_card((folder / CARD_FILE).read_text())
    _mutated(card.meta, where, value)
    (folder / CARD_FILE).write_text(render_card(card))
    _, exc = _bounded(Dataset.load, folder)
    _one_line_distillhub_error(exc)
    key = (where, value if value is None or isinstance(value, (str, int)) else str(value))
    assert (exc is None) == (key in _VALID), (mutation, exc)
    if exc is not None:
        field = getattr(exc, "field", "") or ""
        assert field.startswith(("task", "learner")), (mutation, field, exc)


def test_an_atari_card_keeps_its_own_learner_label():
    ds = Dataset.load(ATARI)
    assert ds.card.meta["learner"]["spec"] == "nature-cnn (alpha_a)"
    made = Dataset.from_tensors(ds.x, ds.y, ds.inner_lr, ds.task, name="t", provenance={"kind": "t"},
                                extras={k: v for k, v in ds.extras.items()})
    assert made.card.meta["learner"]["spec"] == "nature-cnn (alpha_a)"  # not the MLP default


# ------------------------------------------------------------------------------------ class 6: encoder levels
def _upstream(monkeypatch, table: dict[str, dict[str, Any]]) -> None:
    from distillhub.registry import legacy

    monkeypatch.setattr(legacy, "_upstream_table", lambda: table)


def _atari_files(tmp_path: Path) -> tuple[Path, Path]:
    ds = Dataset.load(ATARI)
    distiller = tmp_path / "distiller_sd.pt"
    torch.save({"x": ds.x.clone(), "y": ds.y.clone(), "inner_lr": ds.inner_lr.clone()}, distiller)
    encoder = tmp_path / "encoder_sd.pt"
    torch.save({f"{2 * i}.{kind}": ds.extras[f"encoder.conv{i}.{kind}"].clone() for i in range(3)
                for kind in ("weight", "bias")}, encoder)
    return distiller, encoder


def test_a_level_3_distiller_needs_its_encoder(tmp_path, monkeypatch):
    """A file recognised by sha256 as the authors' level-3 distiller is not imported as the full-distillation
    name when --encoder is left out; with its encoder it is the level-3 set; another folder's encoder is refused."""
    distiller, encoder = _atari_files(tmp_path)
    other = tmp_path / "other_encoder.pt"
    shutil.copy(encoder, other)
    with open(other, "ab") as f:
        f.write(b"\0")  # other bytes, another sha256
    base = "Atari/SpaceInvaders/l3"
    _upstream(monkeypatch, {
        sha256_file(distiller): {"path": f"{base}/distiller_sd.pt", "url": None},
        sha256_file(encoder): {"path": f"{base}/encoder_sd.pt", "url": None},
        sha256_file(other): {"path": "Atari/Centipede/l2/encoder_sd.pt", "url": None},
    })
    with pytest.raises(InvalidDatasetError, match="level-3 distiller .* --encoder .*l3/encoder_sd.pt"):
        import_legacy(distiller)
    rc = main(["import", str(distiller), "-o", str(tmp_path / "out")])
    assert rc == 2 and not (tmp_path / "out").exists()
    with pytest.raises(InvalidDatasetError, match="does not go with"):
        import_legacy(distiller, encoder=other)
    ds = import_legacy(distiller, encoder=encoder)
    assert ds.name == "rl2sl/spaceinvaders-k10-l3" and ds.card.meta["encoder"]["level"] == 3


def test_a_full_distillation_file_takes_no_encoder(tmp_path, monkeypatch):
    distiller, encoder = _atari_files(tmp_path)
    _upstream(monkeypatch, {sha256_file(distiller): {"path": "Atari/SpaceInvaders/fulldistill/d.pt", "url": None}})
    with pytest.raises(InvalidDatasetError, match="takes no --encoder"):
        import_legacy(distiller, encoder=encoder)
    assert import_legacy(distiller).name == "rl2sl/spaceinvaders-k10"


def test_check_inner_lr_reads_numpy_and_torch_scalars():
    from distillhub.limits import check_inner_lr

    assert check_inner_lr(np.float32(0.5)) == 0.5 and check_inner_lr(torch.tensor(2.0)) == 2.0
    for bad in (np.bool_(True), torch.tensor([1.0, 2.0]), "0.1", None):
        with pytest.raises(ValueError):
            check_inner_lr(bad)
