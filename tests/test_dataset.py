"""The dataset artifact (SPEC sections 4 and 7) and the safe import of the authors' legacy files."""

from __future__ import annotations

import builtins
import copy
import hashlib
import math
import pickle
import random

import pytest
import torch
from safetensors.torch import load_file, save_file

from distillhub.card import parse_card, render_card
from distillhub.dataset import CARD_FILE, TENSORS_FILE, Dataset, default_body
from distillhub.errors import DatasetNotFoundError, InvalidDatasetError, UnsafeFileError
from distillhub.families.cartpole import cartpole_task
from distillhub.registry.legacy import import_legacy, safe_torch_load

MARKER = "DISTILLHUB-TEST-PAYLOAD-EXECUTED"
CARTPOLE_2D_K3 = "ND_cartpole/distiller_sd_2dcp_b3.pt"


def make_dataset(k=3, dims=2, lr=0.5, seed=0, **overrides) -> Dataset:
    g = torch.Generator().manual_seed(seed)
    x = overrides.pop("x", torch.randn(k, 4 * dims, generator=g))
    y = overrides.pop("y", torch.randn(k, 2 * dims, generator=g))
    return Dataset.from_tensors(
        x, y, lr, cartpole_task(dims), name="test/cartpole", provenance={"kind": "test", "seed": seed}, **overrides
    )


def _edit_card(folder, fn):
    path = folder / CARD_FILE
    card = parse_card(path.read_text(), validate=False)
    fn(card.meta)
    path.write_text(render_card(card))


def _replace_tensors(folder, tensors):
    """Overwrite the tensors and update the card's sha256, so only the content is wrong."""
    save_file(tensors, str(folder / TENSORS_FILE))
    digest = hashlib.sha256((folder / TENSORS_FILE).read_bytes()).hexdigest()
    _edit_card(folder, lambda m: m.__setitem__("sha256", digest))


# ---------------------------------------------------------------- save / load


def test_save_load_round_trip(tmp_path):
    ds = make_dataset(description="a test dataset")
    folder = ds.save(tmp_path / "ds")
    assert sorted(p.name for p in folder.iterdir()) == sorted([TENSORS_FILE, CARD_FILE])
    back = Dataset.load(folder)
    for key in ("x", "y", "inner_lr"):
        assert torch.equal(getattr(back, key), getattr(ds, key)), key
    assert back.x.dtype == back.y.dtype == back.inner_lr.dtype == torch.float32
    assert back.inner_lr.dim() == 0 and float(back.inner_lr) == 0.5
    assert back.task == ds.task == cartpole_task(2)
    m = back.card.meta
    assert m["name"] == "test/cartpole" and m["k"] == 3 and m["k_min"] == 3
    assert m["task"]["env_id"] == "distillhub/NDCartPole-v0" and m["task"]["env_kwargs"] == {"dims": 2}
    assert m["task"]["observation_shape"] == [8] and m["task"]["action_space"] == {"type": "discrete", "n": 4}
    assert m["inner_optimizer"]["lr"] == 0.5 and m["inner_optimizer"]["name"] == "sgd"
    assert m["provenance"] == {"kind": "test", "seed": 0}
    assert m["description"] == "a test dataset"
    for key in ("license", "citation", "version", "learner", "encoder"):
        assert m[key], key
    assert "# test/cartpole" in back.card.body  # the human half of the card


def test_default_card_body_names_env_kwargs_plainly_and_suggests_the_family_default_eval():
    """The body reads ``(dims=2)``, not a Python dict, and a cart-pole card suggests the plain 100 x 100 eval."""
    body = default_body(make_dataset())
    assert "`distillhub/NDCartPole-v0` (dims=2): a fresh learner" in body
    assert "{'dims'" not in body
    assert "distillhub eval test/cartpole --dist lambda\n" in body


def test_card_sha256_matches_file(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    text = (folder / CARD_FILE).read_text()
    assert text.startswith("---\n")
    digest = hashlib.sha256((folder / TENSORS_FILE).read_bytes()).hexdigest()
    assert parse_card(text).meta["sha256"] == digest


def test_safetensors_has_no_pickle_and_expected_keys(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    tensors = load_file(str(folder / TENSORS_FILE))
    assert set(tensors) == {"x", "y", "inner_lr"}
    assert tensors["x"].shape == (3, 8) and tensors["y"].shape == (3, 4) and tensors["inner_lr"].shape == ()


def test_tampered_tensors_rejected_by_sha256(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    data = bytearray((folder / TENSORS_FILE).read_bytes())
    data[-5] ^= 0x01  # flip one bit of the tensor data: still a valid safetensors file
    (folder / TENSORS_FILE).write_bytes(bytes(data))
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "sha256" and "sha256" in str(info.value)
    assert Dataset.load(folder, verify=False).x.shape == (3, 8)  # the bytes are readable; only the check fails


def test_load_missing_folder(tmp_path):
    with pytest.raises(DatasetNotFoundError):
        Dataset.load(tmp_path / "nothing-here")


@pytest.mark.parametrize("key, bad", [("x", float("nan")), ("x", float("inf")), ("y", float("nan"))])
def test_non_finite_values_rejected_on_construction(key, bad):
    g = torch.Generator().manual_seed(0)
    tensors = {"x": torch.randn(3, 8, generator=g), "y": torch.randn(3, 4, generator=g)}
    tensors[key][1, 2] = bad
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(**tensors)
    assert info.value.field == key
    assert f"`{key}`" in str(info.value) and ("NaN" if math.isnan(bad) else "Inf") in str(info.value)


def test_nan_in_saved_file_rejected_on_load(tmp_path):
    ds = make_dataset()
    folder = ds.save(tmp_path / "ds")
    x = ds.x.clone()
    x[0, 0] = float("nan")
    _replace_tensors(folder, {"x": x, "y": ds.y, "inner_lr": ds.inner_lr})
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "x" and "NaN" in str(info.value)


@pytest.mark.parametrize("shape", [(3, 5), (3,), (2, 4), (3, 4, 1)])
def test_wrong_y_shape_rejected(shape):
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(y=torch.zeros(shape))
    assert info.value.field == "y" and "`y`" in str(info.value)


def test_wrong_x_shape_rejected():
    with pytest.raises(InvalidDatasetError) as info:
        make_dataset(x=torch.zeros(3, 7))
    assert info.value.field == "x"


def test_wrong_y_shape_in_file_rejected_on_load(tmp_path):
    ds = make_dataset()
    folder = ds.save(tmp_path / "ds")
    _replace_tensors(folder, {"x": ds.x, "y": torch.zeros(3, 6), "inner_lr": ds.inner_lr})
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "y"


def test_card_k_mismatch_rejected(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    _edit_card(folder, lambda m: m.__setitem__("k", 4))
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "k" and "k = 4" in str(info.value)


def test_card_action_count_mismatch_rejected(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    _edit_card(folder, lambda m: m["task"]["action_space"].__setitem__("n", 6))
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "task.action_space.n"


@pytest.mark.parametrize("field", ["task", "name", "k", "inner_optimizer", "provenance"])
def test_card_missing_field_named(tmp_path, field):
    folder = make_dataset().save(tmp_path / "ds")
    _edit_card(folder, lambda m: m.pop(field))
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == field and f"`{field}`" in str(info.value)


def test_card_without_front_matter_rejected(tmp_path):
    folder = make_dataset().save(tmp_path / "ds")
    (folder / CARD_FILE).write_text("# just markdown\n")
    with pytest.raises(InvalidDatasetError):
        Dataset.load(folder)


def test_unknown_tensor_rejected(tmp_path):
    ds = make_dataset()
    folder = ds.save(tmp_path / "ds")
    _replace_tensors(folder, {**ds.tensors(), "surprise": torch.zeros(2)})
    with pytest.raises(InvalidDatasetError) as info:
        Dataset.load(folder)
    assert info.value.field == "surprise"


# ---------------------------------------------------------------- training a user's module


class UserNet(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.body = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.Tanh(), torch.nn.Linear(16, 16), torch.nn.ReLU())
        self.head = torch.nn.Linear(16, 4)
        self.register_buffer("scale", torch.tensor(2.0))

    def forward(self, x):
        return self.head(self.body(x * self.scale))


def _manual_step(module, ds):
    net = copy.deepcopy(module)
    opt = torch.optim.SGD(net.parameters(), lr=float(ds.inner_lr))
    opt.zero_grad()
    torch.nn.functional.mse_loss(net(ds.x), ds.y).backward()
    opt.step()
    return net


def _assert_same_params(a, b, atol=1e-6):
    pa, pb = dict(a.named_parameters()), dict(b.named_parameters())
    assert pa.keys() == pb.keys()
    for n, p in pa.items():
        torch.testing.assert_close(p, pb[n], rtol=0, atol=atol, msg=n)


def test_train_module_matches_manual_sgd_step():
    torch.manual_seed(0)
    ds = make_dataset(lr=0.3)
    net = UserNet()
    original = copy.deepcopy(net.state_dict())
    trained = ds.train_module(net)
    assert trained is not net
    _assert_same_params(trained, _manual_step(net, ds))
    assert any(not torch.equal(trained.state_dict()[k], original[k]) for k in original)  # it trained
    for k, v in net.state_dict().items():  # and left the original alone
        assert torch.equal(v, original[k]), k


def test_train_module_inplace():
    torch.manual_seed(1)
    ds = make_dataset(lr=0.3)
    net = UserNet()
    expected = _manual_step(net, ds)
    out = ds.train_module(net, inplace=True)
    assert out is net
    _assert_same_params(net, expected)


def test_train_module_on_published_dataset(cartpole2d_k3):
    torch.manual_seed(2)
    net = UserNet()
    _assert_same_params(cartpole2d_k3.train_module(net), _manual_step(net, cartpole2d_k3), atol=1e-5)


def test_train_module_output_shape_mismatch():
    ds = make_dataset()
    with pytest.raises(InvalidDatasetError):
        ds.train_module(torch.nn.Linear(8, 3))


# ---------------------------------------------------------------- legacy import


def _upstream(name):
    """The upstream file an index card names: ``{"url", "sha256", "bytes", ...}``."""
    from distillhub.registry.index import load_index

    return load_index()[name].source["files"][0]


def test_import_legacy_2d_k3(reference_dir, cartpole2d_k3):
    ds = cartpole2d_k3
    row = _upstream("rl2sl/cartpole-2d-k3")
    assert ds.task == cartpole_task(2) and ds.task.name == "cartpole-2d"
    assert ds.k == 3 and ds.card.meta["k"] == 3 and ds.card.meta["k_min"] == 3
    prov = ds.card.meta["provenance"]
    assert prov["kind"] == "converted"
    assert prov["source_url"] == row["url"]
    assert prov["source_url"].startswith("https://github.com/wconnorr/RL-to-SL_Distillation/")
    digest = hashlib.sha256((reference_dir / CARTPOLE_2D_K3).read_bytes()).hexdigest()
    assert prov["source_sha256"] == digest == row["sha256"]
    raw = torch.load(reference_dir / CARTPOLE_2D_K3, map_location="cpu", weights_only=True)
    assert torch.equal(ds.x, raw["x"].float()) and torch.equal(ds.y, raw["y"].float())
    assert float(ds.inner_lr) == pytest.approx(float(raw["inner_lr"]))


def test_import_legacy_then_save_load(reference_dir, cartpole2d_k3, tmp_path):
    ds = copy.deepcopy(cartpole2d_k3)
    folder = ds.save(tmp_path / "imported")
    back = Dataset.load(folder)
    assert torch.equal(back.x, cartpole2d_k3.x) and torch.equal(back.y, cartpole2d_k3.y)
    assert back.card.meta["provenance"]["source_url"] == cartpole2d_k3.card.meta["provenance"]["source_url"]
    assert "Converted from" in back.card.body


def test_import_legacy_explicit_k_and_task_checked(reference_dir):
    path = reference_dir / CARTPOLE_2D_K3
    assert import_legacy(path, k=3, task="cartpole-2d").k == 3
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(path, k=4)
    assert info.value.field == "k"
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(path, task="cartpole-3d")
    assert info.value.field == "x"


def test_import_legacy_unknown_file_records_local_provenance(tmp_path):
    g = torch.Generator().manual_seed(0)
    path = tmp_path / "mine.pt"
    torch.save({"x": torch.randn(4, 12, generator=g), "y": torch.randn(4, 6, generator=g), "inner_lr": torch.tensor(0.1)}, path)
    ds = import_legacy(path)
    assert ds.task.name == "cartpole-3d" and ds.k == 4 and ds.name == "mine"
    prov = ds.card.meta["provenance"]
    assert prov["source_url"] is None and prov["source_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def test_import_legacy_shape_mismatch(tmp_path):
    path = tmp_path / "bad.pt"
    torch.save({"x": torch.zeros(3, 7), "y": torch.zeros(3, 4), "inner_lr": torch.tensor(0.1)}, path)
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(path)
    assert info.value.field == "x"


def test_import_legacy_missing_tensor(tmp_path):
    path = tmp_path / "partial.pt"
    torch.save({"x": torch.zeros(3, 8), "inner_lr": torch.tensor(0.1)}, path)
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(path)
    assert info.value.field == "y"


def test_import_legacy_nan(tmp_path):
    path = tmp_path / "nan.pt"
    x = torch.zeros(3, 8)
    x[0, 0] = float("nan")
    torch.save({"x": x, "y": torch.zeros(3, 4), "inner_lr": torch.tensor(0.1)}, path)
    with pytest.raises(InvalidDatasetError) as info:
        import_legacy(path)
    assert info.value.field == "x"


class _Payload:
    """Unpickling this calls ``print(MARKER)``: harmless, but proof that code ran."""

    def __reduce__(self):
        return (builtins.print, (MARKER,))


def _write_payloads(tmp_path):
    torch_file = tmp_path / "evil_torch.pt"
    torch.save({"x": _Payload(), "y": torch.zeros(3, 4), "inner_lr": torch.tensor(0.1)}, torch_file)
    raw_file = tmp_path / "evil_raw.pt"
    raw_file.write_bytes(pickle.dumps({"x": _Payload()}, protocol=2))
    return [torch_file, raw_file]


def test_pickle_payload_is_live(tmp_path, capfd):
    """Control: without weights_only the file really would run its payload (so the next test means something)."""
    torch_file, raw_file = _write_payloads(tmp_path)
    torch.load(torch_file, weights_only=False)
    pickle.loads(raw_file.read_bytes())
    assert capfd.readouterr().out.count(MARKER) == 2


def test_pickle_executing_file_refused_and_never_run(tmp_path, capfd):
    for path in _write_payloads(tmp_path):
        with pytest.raises(UnsafeFileError) as info:
            import_legacy(path)
        assert "pickle" in str(info.value)
        with pytest.raises(UnsafeFileError):
            safe_torch_load(path)
    captured = capfd.readouterr()
    assert MARKER not in captured.out and MARKER not in captured.err


def test_truncated_pt_rejected(reference_dir, tmp_path):
    data = (reference_dir / CARTPOLE_2D_K3).read_bytes()
    path = tmp_path / "truncated.pt"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InvalidDatasetError):
        import_legacy(path)


def test_missing_pt_rejected(tmp_path):
    with pytest.raises(DatasetNotFoundError):
        import_legacy(tmp_path / "absent.pt")


_CORRUPT = {
    "random-bytes": random.Random(0).randbytes(512),
    "empty": b"",
    "text": b"hello, this is not a torch file\n",
}


@pytest.mark.parametrize("kind", sorted(_CORRUPT))
def test_corrupt_pt_rejected_as_invalid(tmp_path, kind):
    path = tmp_path / f"{kind}.pt"
    path.write_bytes(_CORRUPT[kind])
    with pytest.raises(InvalidDatasetError):
        import_legacy(path)


def test_save_refuses_what_is_not_a_folder_with_distillhubs_own_errors(tmp_path):
    """Dataset.save of a non-path, a file, a device or an empty name: one line, a distillhub exception that is also
    the matching built-in (TypeError, OSError), and nothing written."""
    from distillhub.api import load
    from distillhub.errors import DistillhubError

    ds = load("cartpole-1d-k2")
    (tmp_path / "file.txt").write_text("keep me")
    for bad, builtin in ((3, TypeError), (None, TypeError), ("", OSError), (tmp_path / "file.txt", OSError),
                         ("/dev/null", OSError), (tmp_path / "file.txt" / "sub", OSError)):
        with pytest.raises(DistillhubError) as info:
            ds.save(bad)
        assert isinstance(info.value, builtin) and "\n" not in str(info.value)
    assert (tmp_path / "file.txt").read_text() == "keep me"
    assert ds.save(tmp_path / "ok").is_dir()
