"""The registry: index contract, pull through mirrors and a real HTTP server, cache, verify, rm."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from distillhub.card import parse_card, render_card
from distillhub.dataset import sha256_file
from distillhub.errors import ChecksumError, DatasetNotFoundError, InvalidDatasetError, SourceUnavailableError
from distillhub.registry import bundled_path, load_dataset
from distillhub.registry.index import index_dir, load_index, read_index_card, resolve
from distillhub.registry.legacy import known_upstream
from distillhub.registry.ops import list_datasets, pull, remove, search, show, verify
from distillhub.registry.sources import mirror_path

try:
    from clitools import run_cli as _cli
except ImportError:  # run from the project root as a package
    from tests.clitools import run_cli as _cli

ROOT = Path(__file__).resolve().parents[1]
CARDS = sorted((ROOT / "cards").glob("*/*.md"))


# ------------------------------------------------------------------------------------------ contract
@pytest.mark.parametrize("path", CARDS, ids=lambda p: p.relative_to(ROOT / "cards").as_posix())
def test_every_index_card_loads_and_validates(path):
    entry = read_index_card(path, ROOT / "cards")
    meta = entry.card.meta
    assert entry.name == path.relative_to(ROOT / "cards").with_suffix("").as_posix()
    assert entry.name.split("/")[0] in ("distillhub", "rl2sl")
    src = meta["source"]
    if src["kind"] == "bundled":
        artifact = bundled_path(src["path"])
        assert artifact is not None and sha256_file(artifact / "dataset.safetensors") == meta["sha256"]
    if src["kind"] == "legacy":  # the authors' published files, as the package knows them (upstream.json)
        for f in src["files"]:
            known = known_upstream(f["sha256"])
            assert known is not None and known["url"] == f["url"] and known["bytes"] == f["bytes"], f["url"]


BUNDLED_CARDS = [p for p in CARDS if p.parent.name == "distillhub"]


@pytest.mark.parametrize("path", BUNDLED_CARDS, ids=lambda p: p.stem)
def test_a_bundled_datasets_index_card_states_what_its_own_card_states(path):
    """`distillhub list`, `show` and the site read the index card; a re-measured dataset card (its results, its
    fidelity block) must reach it (python scripts/make_cards.py)."""
    meta = read_index_card(path, ROOT / "cards").card.meta
    own = load_dataset(bundled_path(meta["source"]["path"])).card.meta
    for key in ("results", "fidelity", "sha256", "provenance"):
        assert meta.get(key) == own.get(key), f"{path.name}: `{key}` differs; run python scripts/make_cards.py"


@pytest.mark.parametrize("path", CARDS, ids=lambda p: p.relative_to(ROOT / "cards").as_posix())
def test_every_card_use_block_names_the_card_and_parses(path):
    """The commands a card's Use block shows are ones the CLI accepts (a paper card pulls, then evaluates)."""
    from distillhub.cli import build_parser

    entry = read_index_card(path, ROOT / "cards")
    block = entry.card.body.split("## Use", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    lines = [ln.split() for ln in block.splitlines() if ln.strip()]
    names = {entry.name, entry.name.removeprefix("distillhub/")}  # ours resolve unqualified too
    assert lines and all(ln[0] == "distillhub" and ln[2] in names for ln in lines), block
    assert [ln[1] for ln in lines] == (["pull", "eval"] if entry.source["kind"] == "legacy" else ["eval"])
    for ln in lines:
        try:
            build_parser().parse_args(ln[1:])
        except SystemExit as exc:
            pytest.fail(f"{' '.join(ln)} does not parse (exit {exc.code})")


LEGACY_CARDS = [p for p in CARDS if read_index_card(p).source["kind"] == "legacy"]


@pytest.mark.parametrize("path", LEGACY_CARDS, ids=lambda p: p.relative_to(ROOT / "cards").as_posix())
def test_legacy_cards_pin_the_authors_files(path, reference_dir):
    """Every upstream file a card names is in the mirror at its URL's path, with the card's size and sha256."""
    for f in read_index_card(path).source["files"]:
        local = mirror_path(f["url"], reference_dir)
        assert local is not None, f"the mirror holds no copy of {f['url']}"
        assert local.stat().st_size == f["bytes"] and sha256_file(local) == f["sha256"], f["url"]


def test_index_registers_what_the_issue_lists():
    names = set(load_index())
    for n in ["rl2sl/cartpole-3d-k4", "rl2sl/cartpole-3d-k512", "rl2sl/centipede-k10", "rl2sl/centipede-k10-l2",
              "rl2sl/spaceinvaders-k4-l3", "rl2sl/hopper-k64", "distillhub/cartpole-2d-k3"]:
        assert n in names
    assert sum(n.startswith("rl2sl/cartpole") for n in names) == 10
    assert sum(n.startswith("rl2sl/") and n.endswith("-k64") for n in names) == 8  # the authors' eight MuJoCo sets
    assert "distillhub/reacher-k64" in names  # ours, distilled for the MuJoCo issue


def test_reacher_resolves_to_ours_with_its_frozen_statistics():
    assert resolve("reacher-k64").name == "distillhub/reacher-k64"  # ours before the authors' rl2sl/reacher-k64
    ds = load_dataset("reacher-k64")
    assert ds.task.env_id == "Reacher-v4"
    assert {"y_logstd", "obs_mean", "obs_var"} <= set(ds.extras)
    from distillhub.evaluate.core import evaluate

    res = evaluate(ds, "lambda", n_learners=4, n_episodes=2, seed=7)
    assert "frozen obs_mean/obs_var" in res.note
    assert res.scores.mean() > -20  # the issue's bar; the uniform random agent scores about -43


def test_unqualified_names_resolve_ours_first():
    assert resolve("cartpole-2d-k3").name == "distillhub/cartpole-2d-k3"
    assert resolve("centipede-k10").name == "rl2sl/centipede-k10"
    with pytest.raises(DatasetNotFoundError, match="did you mean `centipede-k10`"):
        resolve("centipede-k01")


def test_mistyped_namespaced_names_get_a_did_you_mean():
    """`rl2sl/...` is a name, not a path: the suggestion must not give way to "no such file or folder"."""
    for typo, meant in [("rl2sl/centipede-k1O", "rl2sl/centipede-k10"), ("distillhub/cartpole-2d-k33", None)]:
        with pytest.raises(DatasetNotFoundError, match="did you mean") as info:
            load_dataset(typo)
        assert meant is None or f"did you mean `{meant}`" in str(info.value)
    with pytest.raises(DatasetNotFoundError, match="no such file or folder"):
        load_dataset("some/folder/centipede-k10")  # a path still reads as one
    proc = _cli("eval", "rl2sl/centipede-k1O", "--agents", "2", "--episodes", "1", "--no-progress", check=False)
    assert proc.returncode == 2 and "did you mean `rl2sl/centipede-k10`" in proc.stderr, proc.stderr


def test_malformed_card_names_the_field(tmp_path):
    good = (ROOT / "cards/rl2sl/cartpole-3d-k4.md").read_text()
    card = parse_card(good)
    (tmp_path / "rl2sl").mkdir()
    for field, breaker in [("source.kind", lambda m: m["source"].update(kind="ftp")),
                           ("source.files[0].sha256", lambda m: m["source"]["files"][0].update(sha256="abc")),
                           ("source.files[0].bytes", lambda m: m["source"]["files"][0].update(bytes="1 MB")),
                           ("k", lambda m: m.update(k="four")),
                           ("task", lambda m: m.pop("task"))]:
        bad = card.copy()
        breaker(bad.meta)
        p = tmp_path / "rl2sl/cartpole-3d-k4.md"
        p.write_text(render_card(bad))
        with pytest.raises(InvalidDatasetError) as info:
            read_index_card(p, tmp_path)
        assert info.value.field == field and f"`{field}`" in str(info.value)


# ------------------------------------------------------------------------------------------ pull via mirror
def test_pull_centipede_through_the_mirror_converts_and_caches(reference_dir, isolated_cache):
    ds = pull("centipede-k10", mirror=reference_dir, progress=False)
    assert ds.name == "rl2sl/centipede-k10" and ds.k == 10 and tuple(ds.x.shape) == (10, 4, 84, 84)
    assert ds.path.is_relative_to(isolated_cache)
    conv = ds.card.meta["provenance"]["conversion"]
    assert conv["loader"] == "torch.load(weights_only=True)" and conv["from"][0]["sha256"].startswith("30361e27")
    assert list_datasets(namespace="rl2sl", task="centipede", k=10).set_index("name").loc["rl2sl/centipede-k10", "cached"]
    # a second pull is served from the cache: no mirror needed, none consulted
    again = pull("rl2sl/centipede-k10@1.0.0", mirror=None, progress=False)
    assert again.path == ds.path
    assert verify()["ok"].all()


def test_pull_encoder_level_dataset(reference_dir):
    ds = pull("rl2sl/centipede-k10-l2", mirror=reference_dir, progress=False)
    assert ds.card.meta["encoder"]["level"] == 2
    assert sorted(ds.extras) == ["encoder.conv0.bias", "encoder.conv0.weight", "encoder.conv1.bias", "encoder.conv1.weight"]


def test_tampered_mirror_is_refused_with_both_hashes_and_a_clean_cache(reference_dir, tmp_path, isolated_cache):
    mirror = tmp_path / "mirror"
    shutil.copytree(reference_dir / "ND_cartpole", mirror / "ND_cartpole")
    target = mirror / "ND_cartpole/distiller_sd_3dcp_b4.pt"
    data = bytearray(target.read_bytes())
    data[-20] ^= 0xFF
    target.write_bytes(bytes(data))
    expected = read_index_card(ROOT / "cards/rl2sl/cartpole-3d-k4.md").source["files"][0]["sha256"]
    with pytest.raises(ChecksumError) as info:
        pull("rl2sl/cartpole-3d-k4", mirror=mirror, progress=False)
    assert info.value.expected == expected and info.value.actual == sha256_file(target)
    assert expected in str(info.value) and info.value.actual in str(info.value)
    leftovers = [p for p in isolated_cache.rglob("*") if p.is_file() and p.parts[len(isolated_cache.parts)] != "locks"]
    assert leftovers == []
    proc = _cli("pull", "rl2sl/cartpole-3d-k4", "--mirror", str(mirror), "--no-progress", check=False)
    assert proc.returncode == 2 and expected in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_offline_list_show_pull_eval_of_cached_names(reference_dir):
    _cli("pull", "rl2sl/cartpole-3d-k4", "--mirror", str(reference_dir), "--no-progress")
    env = {"HF_HUB_OFFLINE": "1", "DISTILLHUB_OFFLINE": "1"}
    assert "rl2sl/cartpole-3d-k4" in _cli("list", "--json", env=env).stdout
    assert "sha256" in _cli("show", "cartpole-3d-k4", env=env).stdout
    _cli("pull", "rl2sl/cartpole-3d-k4", "--no-progress", env=env)
    out = _cli("eval", "rl2sl/cartpole-3d-k4", "--agents", "3", "--episodes", "2", "--no-progress", env=env).stdout
    assert "rl2sl/cartpole-3d-k4" in out
    # and a name that is not cached fails in one line
    proc = _cli("pull", "rl2sl/cartpole-4d-k5", "--no-progress", env=env, check=False)
    assert proc.returncode == 2 and "offline" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_pull_then_eval_by_name_cli(reference_dir):
    _cli("pull", "rl2sl/cartpole-3d-k4", "--mirror", str(reference_dir), "--no-progress")
    out = _cli("eval", "rl2sl/cartpole-3d-k4", "--agents", "20", "--episodes", "10", "--format", "json", "--no-progress").stdout
    row = json.loads(out)[0]
    assert row["dataset"] == "rl2sl/cartpole-3d-k4" and row["n_learners"] == 20 and row["mean"] > 100


def test_search_show_rm_verify(reference_dir, isolated_cache):
    assert set(search("centipede")["name"]) == {"distillhub/centipede-k10-l4", "rl2sl/centipede-k10",
                                                "rl2sl/centipede-k10-l1", "rl2sl/centipede-k10-l2",
                                                "rl2sl/centipede-k10-l3"}  # ours (issue 10) and the authors' four
    assert show("hopper-k64")["meta"]["task"]["env_id"] == "Hopper-v4"
    ds = pull("rl2sl/cartpole-1d-k2", mirror=reference_dir, progress=False)
    # corrupt the cached copy: verify reports it
    p = ds.path / "dataset.safetensors"
    p.write_bytes(p.read_bytes()[:-1] + b"\x00")
    report = verify(["rl2sl/cartpole-1d-k2"])
    assert not report["ok"].iloc[0]
    assert verify(["cartpole-1d-k2"])["ok"].all()  # ours, bundled: verified in the package
    assert remove("rl2sl/cartpole-1d-k2") and not ds.path.exists()
    with pytest.raises(DatasetNotFoundError, match="not cached"):
        remove("rl2sl/cartpole-1d-k2")


def test_mirror_without_the_file_and_unknown_names_fail_clearly(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceUnavailableError, match="holds no copy"):
        pull("rl2sl/cartpole-3d-k4", mirror=tmp_path / "empty", progress=False)
    proc = _cli("pull", "centipede-k1O", "--no-progress", check=False)
    assert proc.returncode == 2 and "did you mean" in proc.stderr
    proc = _cli("show", "rl2sl/nothing-here", check=False)
    assert proc.returncode == 2 and "unknown dataset" in proc.stderr


def test_load_dataset_pulls_registered_names_on_first_use(reference_dir, monkeypatch):
    monkeypatch.setenv("DISTILLHUB_MIRROR", str(reference_dir))
    ds = load_dataset("rl2sl/cartpole-2d-k3")
    assert ds.k == 3 and ds.path is not None
    monkeypatch.delenv("DISTILLHUB_MIRROR")
    assert load_dataset("cartpole-2d-k3").name == "cartpole-2d-k3"  # ours, bundled
    assert index_dir() == ROOT / "cards"


def test_list_sorts_and_filters_on_the_cards_fidelity_block(tmp_path):
    """`distillhub list --sort fidelity` puts the dataset whose one-step score ranks architectures best first and
    those without a study last; `--min-fidelity` keeps the studied ones at or above the threshold."""
    index = tmp_path / "cards"
    shutil.copytree(ROOT / "cards", index)
    for name, rho in (("cartpole-2d-k3", 0.41), ("cartpole-5d-k6", 0.83)):
        path = index / "distillhub" / f"{name}.md"
        card = parse_card(path.read_text())
        card.meta["fidelity"] = {"study": "test", "spearman": {"value": rho, "ci": [rho - 0.1, rho + 0.1]}}
        path.write_text(render_card(card))
    env = {"DISTILLHUB_INDEX": str(index)}
    rows = json.loads(_cli("list", "--namespace", "distillhub", "--sort", "fidelity", "--json", env=env).stdout)
    assert [r["name"] for r in rows[:2]] == ["distillhub/cartpole-5d-k6", "distillhub/cartpole-2d-k3"]
    assert [r["fidelity"] for r in rows[:3]] == [0.83, 0.41, None]
    kept = json.loads(_cli("list", "--min-fidelity", "0.5", "--json", env=env).stdout)
    assert [r["name"] for r in kept] == ["distillhub/cartpole-5d-k6"]
    table = _cli("list", "--min-fidelity", "0.4", env=env).stdout
    assert "0.83" in table and "0.41" in table and "hopper" not in table
    by_score = json.loads(_cli("list", "--namespace", "distillhub", "--sort", "lambda", "--json", env=env).stdout)
    scores = [float(r["lambda"].split(" ")[0]) for r in by_score if r["lambda"]]
    assert scores == sorted(scores, reverse=True) and len(scores) == len(BUNDLED_CARDS)
    # a study whose return is too noisy to rank lists the curve area's rho, where that is worth ranking, else none
    path = index / "distillhub" / "cartpole-3d-k4.md"
    card = parse_card(path.read_text())
    card.meta["fidelity"] = {"spearman": {"value": -0.14}, "spearman_auc": 0.24,
                             "ground_truth": {"trusted": False, "noise_ceiling_auc": 0.85, "min_ceiling": 0.8}}
    path.write_text(render_card(card))
    rows = json.loads(_cli("list", "--task", "cartpole-3d", "--namespace", "distillhub", "--json", env=env).stdout)
    assert rows[0]["fidelity"] == 0.24
    card.meta["fidelity"]["ground_truth"]["noise_ceiling_auc"] = 0.6
    path.write_text(render_card(card))
    rows = json.loads(_cli("list", "--task", "cartpole-3d", "--namespace", "distillhub", "--json", env=env).stdout)
    assert rows[0]["fidelity"] is None
    bad = _cli("list", "--min-fidelity", "1.5", check=False)
    assert bad.returncode == 2 and "from -1 to 1" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
