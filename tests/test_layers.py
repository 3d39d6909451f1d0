"""The import direction (README, "Architecture"): the layers contracts in pyproject.toml hold, no two modules
import each other in a cycle (TYPE_CHECKING imports included), and the check does catch an upward import."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import tomllib

grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (the test extra)")

ROOT = Path(__file__).resolve().parents[1]


def _contracts() -> list[dict]:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["tool"]["importlinter"]["contracts"]


def _layers(contract: dict) -> list:
    """import-linter's layer strings as grimp layers: ``a | b`` are siblings that must not import each other."""
    out = []
    for text in contract["layers"]:
        names = [n.strip() for n in text.split("|")]
        out.append(grimp.Layer(*names, independent=True) if len(names) > 1 else names[0])
    return out


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph("distillhub", include_external_packages=False, cache_dir=None)


def _illegal(graph, contract: dict) -> set:
    containers = set(contract.get("containers", [])) or None
    return graph.find_illegal_dependencies_for_layers(layers=_layers(contract), containers=containers)


def _describe(deps) -> list[str]:
    return sorted(f"{d.importer} -> {d.imported}: {[(r.importer, r.imported) for r in d.routes][:2]}" for d in deps)


def test_every_layers_contract_holds(graph):
    contracts = [c for c in _contracts() if c["type"] == "layers"]
    assert {c["id"] for c in contracts} >= {"layers", "registry", "evaluate", "distill"}
    for contract in contracts:
        assert not _illegal(graph, contract), (contract["name"], _describe(_illegal(graph, contract)))


def test_every_module_of_the_package_has_a_layer(graph):
    (main,) = [c for c in _contracts() if c["id"] == "layers"]
    named = {n.strip() for text in main["layers"] for n in text.split("|")}
    top = {m.split(".")[1] for m in graph.modules if m.count(".") >= 1}
    missing = sorted(f"distillhub.{t}" for t in top if f"distillhub.{t}" not in named)
    assert not missing, f"modules with no layer in pyproject.toml: {missing}"


def _cycles(graph) -> list[list[str]]:
    adj = {m: set(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10_000))
    try:
        for m in sorted(adj):
            if m not in index:
                visit(m)
    finally:
        sys.setrecursionlimit(limit)
    return found


def test_no_import_cycles(graph):
    assert _cycles(graph) == []


def _fresh():
    return grimp.build_graph("distillhub", include_external_packages=False, cache_dir=None)


def test_an_upward_import_breaks_the_contract_and_a_cycle_is_found():
    """The check is not vacuous: an import from the lowest layer up to the CLI, added to the graph, is
    reported as illegal, and an import back from the evaluator's rollouts to its cells makes a cycle."""
    (main,) = [c for c in _contracts() if c["id"] == "layers"]
    copy = _fresh()
    copy.add_import(importer="distillhub.errors", imported="distillhub.cli")
    illegal = _illegal(copy, main)
    assert any(d.importer == "distillhub.errors" and d.imported == "distillhub.cli" for d in illegal), _describe(illegal)
    (evaluate,) = [c for c in _contracts() if c["id"] == "evaluate"]
    copy = _fresh()
    copy.add_import(importer="distillhub.evaluate.rollout", imported="distillhub.evaluate.core")
    assert _illegal(copy, evaluate)
    assert any({"distillhub.evaluate.core", "distillhub.evaluate.rollout"} <= set(c) for c in _cycles(copy))
