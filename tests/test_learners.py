"""Learners (SPEC sections 3-4): specs as data, the paper's distributions, architecture grids,
batched stacks that compute exactly what each learner alone computes, and initialisation gains."""

from __future__ import annotations

import json
import math

import pytest
import torch

from distillhub.errors import InvalidSpecError, UnknownNameError
from distillhub.learners import (
    DISTRIBUTIONS,
    LearnerBatch,
    LearnerSpec,
    MLPStack,
    get_distribution,
    grid_distributions,
    parse_arch_grid,
)

SPECS = [
    LearnerSpec(),
    LearnerSpec(L=0),
    LearnerSpec(L=1, h=32, act="relu"),
    LearnerSpec(L=6, h=64, act="linear"),
    LearnerSpec(L=3, h=256, init="xavier"),
    LearnerSpec(init="xavier", gain=1.0),
    LearnerSpec(gain=1.0),
    LearnerSpec(gain=0.5, out_gain=0.25),
    LearnerSpec(L=2, h=1, act="relu", init="xavier", out_gain=1.0),
    LearnerSpec(L=3, h=17, act="elu", init="kaiming"),
    LearnerSpec(L=1, h=300, act="leaky_relu", init="default", out_gain=1.0),
    LearnerSpec(L=4, h=8, act="linear", init="default", gain=0.5),
]


# ---------------------------------------------------------------- specs


@pytest.mark.parametrize("spec", SPECS, ids=str)
def test_spec_string_round_trip(spec):
    text = str(spec)
    assert text.startswith("mlp(") and f"L={spec.L}" in text and f"h={spec.h}" in text
    assert LearnerSpec.parse(text) == spec


@pytest.mark.parametrize("spec", SPECS, ids=str)
def test_spec_dict_round_trip(spec):
    d = spec.to_dict()
    assert d["L"] == spec.L and d["h"] == spec.h and d["act"] == spec.act and d["init"] == spec.init
    assert LearnerSpec.from_dict(d) == spec
    assert LearnerSpec.from_dict(json.loads(json.dumps(d))) == spec  # survives a card / JSON file


@pytest.mark.parametrize("spec", [LearnerSpec(gain=math.sqrt(2.0)), LearnerSpec(out_gain=1 / 3)], ids=str)
def test_spec_string_round_trip_full_precision(spec):
    assert LearnerSpec.parse(str(spec)) == spec


def test_spec_parse_defaults_and_whitespace():
    assert LearnerSpec.parse("mlp()") == LearnerSpec()
    assert LearnerSpec.parse(" mlp( L = 3 , h=128, act=relu ) ") == LearnerSpec(L=3, h=128, act="relu")
    assert LearnerSpec.parse("mlp(L=2,h=64,act=tanh,init=orthogonal)") == LearnerSpec()


@pytest.mark.parametrize(
    "text",
    [
        "",
        "mlp",
        "mlp(L=2",
        "L=2,h=64",
        "mlp(L)",
        "mlp(L=)",
        "mlp(L=x)",
        "mlp(L=2.5)",
        "mlp(L=-1)",
        "mlp(h=0)",
        "mlp(gain=abc)",
        "mlp(q=1)",
        "mlp(act=sigmoid)",
        "mlp(init=lecun)",
        "mlp(act=Identity)",
        "cnn(L=2)",
    ],
)
def test_malformed_spec_raises(text):
    with pytest.raises(InvalidSpecError):
        LearnerSpec.parse(text)


@pytest.mark.parametrize("d", [{"L": 2, "width": 3}, {"L": "2"}, {"h": -4}, {"act": "gelu"}])
def test_malformed_spec_dict_raises(d):
    with pytest.raises(InvalidSpecError):
        LearnerSpec.from_dict(d)


@pytest.mark.parametrize("text", ["mlp(gain=nan)", "mlp(out_gain=inf)"])
def test_non_finite_gain_rejected(text):
    with pytest.raises(InvalidSpecError):
        LearnerSpec.parse(text)


def test_existing_spec_strings_keep_their_meaning():
    """The grammar grew (elu, leaky_relu, identity; kaiming, default): old strings parse as before."""
    assert str(LearnerSpec()) == "mlp(L=2,h=64,act=tanh,init=orthogonal)"
    assert LearnerSpec().layer_gains() == [math.sqrt(2), math.sqrt(2), 0.01]
    assert LearnerSpec(init="xavier", gain=1.0).layer_gains() == [1.0, 1.0, 1.0]
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    a = MLPStack.init([LearnerSpec(init="xavier")], IN, OUT, g1)
    w = torch.empty(64, IN)
    torch.nn.init.xavier_normal_(w, gain=math.sqrt(2), generator=g2)
    assert torch.equal(a.params[0][0], w.T)  # the same draws from the generator as before
    assert all(torch.all(a.params[j] == 0) for j in (1, 3, 5))


def test_identity_is_another_name_for_linear():
    spec = LearnerSpec.parse("mlp(L=3,h=32,act=identity)")
    assert spec == LearnerSpec(L=3, h=32, act="linear") == LearnerSpec(L=3, h=32, act="identity")
    assert str(spec) == "mlp(L=3,h=32,act=linear,init=orthogonal)"  # one architecture, one id


@pytest.mark.parametrize("act, fn", [
    ("elu", torch.nn.ELU()), ("leaky_relu", torch.nn.LeakyReLU(0.01)), ("relu", torch.nn.ReLU()), ("linear", None),
])
def test_new_activations_match_torch_modules(act, fn):
    spec = LearnerSpec(L=2, h=16, act=act)
    stack = MLPStack.init([spec], IN, OUT, torch.Generator().manual_seed(0))
    ws = _torch_layout(stack)
    layers = []
    for i, w in enumerate(ws):
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.zero_()
        layers += [lin] + ([fn] if fn is not None and i < len(ws) - 1 else [])
    net = torch.nn.Sequential(*layers)
    _, _, obs = _data(4)
    torch.testing.assert_close(stack.forward(obs)[0], net(obs), rtol=0, atol=1e-6)
    with torch.no_grad():  # the in-place inference path computes the same
        torch.testing.assert_close(stack.forward(obs[None])[0], net(obs), rtol=0, atol=1e-6)


def test_default_init_is_torch_nn_linear():
    """``init=default`` with gain 1 everywhere is exactly nn.Linear's own initialisation, biases included."""
    spec = LearnerSpec(L=2, h=24, init="default", out_gain=1.0)
    stack = MLPStack.init([spec], IN, OUT, torch.Generator().manual_seed(11))
    torch.manual_seed(11)
    lins = [torch.nn.Linear(IN, 24), torch.nn.Linear(24, 24), torch.nn.Linear(24, OUT)]
    for j, lin in enumerate(lins):
        assert torch.equal(stack.params[2 * j][0], lin.weight.detach().T)
        assert torch.equal(stack.params[2 * j + 1][0], lin.bias.detach())
    scaled = MLPStack.init([LearnerSpec(L=2, h=24, init="default")], IN, OUT, torch.Generator().manual_seed(11))
    assert torch.equal(scaled.params[0], stack.params[0])  # hidden layers at torch's own scale
    torch.testing.assert_close(scaled.params[4], 0.01 * stack.params[4])  # output times out_gain (0.01)
    torch.testing.assert_close(scaled.params[5], 0.01 * stack.params[5])


def test_kaiming_init_scale():
    stack = MLPStack.init([LearnerSpec(L=2, h=256, init="kaiming")], 64, 32, torch.Generator().manual_seed(0))
    ws = _torch_layout(stack)
    assert ws[0].std().item() == pytest.approx(math.sqrt(2 / 64), rel=0.03)
    assert ws[1].std().item() == pytest.approx(math.sqrt(2 / 256), rel=0.03)
    assert ws[2].std().item() == pytest.approx(0.01 / math.sqrt(256), rel=0.05)


def test_default_init_padding_is_exact():
    """Nonzero biases (init=default) still leave padded units at zero in a mixed-width stack."""
    specs = [LearnerSpec(L=2, h=32, init="default", act="elu"), LearnerSpec(L=2, h=12, init="default", act="elu")]
    x, y, obs = _data(5)
    batch = LearnerBatch.init(specs, IN, OUT, torch.Generator().manual_seed(1))
    g = torch.Generator().manual_seed(1)
    singles = [MLPStack.init([s], IN, OUT, g) for s in specs]
    out = batch.unsort(batch.trained(x, y, 0.5).forward(obs))
    for i, single in enumerate(singles):
        torch.testing.assert_close(out[i], single.trained(x, y, 0.5).forward(obs)[0], rtol=0, atol=1e-5)


def test_invalid_spec_error_is_a_value_error():
    with pytest.raises(ValueError):
        LearnerSpec.parse("mlp(L=x)")


# ---------------------------------------------------------------- distributions


def test_the_six_paper_distributions_exist():
    assert set(DISTRIBUTIONS) >= {"lambda", "ortho-1", "xe", "xe-1", "random-h", "random-L"}


@pytest.mark.parametrize(
    "name, expected",
    [
        ("lambda", LearnerSpec(L=2, h=64, act="tanh", init="orthogonal")),
        ("ortho-1", LearnerSpec(init="orthogonal", gain=1.0)),
        ("xe", LearnerSpec(init="xavier")),
        ("xe-1", LearnerSpec(init="xavier", gain=1.0)),
    ],
)
def test_fixed_distributions(name, expected):
    specs = get_distribution(name).sample(5, torch.Generator().manual_seed(0))
    assert specs == [expected] * 5
    gains = expected.layer_gains()
    if expected.gain is None:
        assert gains == pytest.approx([math.sqrt(2), math.sqrt(2), 0.01])
    else:
        assert gains == [1.0, 1.0, 1.0]  # the override includes the output layer


def test_random_h_distribution():
    specs = get_distribution("random-h").sample(3000, torch.Generator().manual_seed(0))
    hs = [s.h for s in specs]
    assert all(isinstance(h, int) and 32 <= h <= 256 for h in hs)
    assert min(hs) == 32 and max(hs) == 256  # both ends reachable
    assert len(set(hs)) > 200  # uniform over the 225 integers, not a handful of values
    assert all(s.L == 2 and s.act == "tanh" and s.init == "orthogonal" and s.gain is None for s in specs)


def test_random_L_distribution_is_linear_as_the_authors_ran_it():
    dist = get_distribution("random-L")
    specs = dist.sample(600, torch.Generator().manual_seed(0))
    depths = [s.L for s in specs]
    assert set(depths) == {1, 2, 3, 4, 5, 6}
    counts = [depths.count(L) for L in range(1, 7)]
    assert min(counts) > 60  # roughly uniform (expected 100 each)
    assert all(s.h == 64 and s.act == "linear" and s.init == "orthogonal" and s.gain is None for s in specs)
    assert "linear" in dist.note


def test_random_distributions_are_seeded():
    for name in ("random-h", "random-L"):
        a = get_distribution(name).sample(50, torch.Generator().manual_seed(7))
        b = get_distribution(name).sample(50, torch.Generator().manual_seed(7))
        c = get_distribution(name).sample(50, torch.Generator().manual_seed(8))
        assert a == b and a != c


def test_spec_string_is_a_distribution():
    d = get_distribution("mlp(L=3,h=16,act=relu)")
    assert d.sample(2, torch.Generator()) == [LearnerSpec(L=3, h=16, act="relu")] * 2


def test_unknown_distribution_did_you_mean():
    with pytest.raises(UnknownNameError) as info:
        get_distribution("lamda")
    msg = str(info.value)
    assert "did you mean" in msg and "`lambda`" in msg
    assert "random-h" in msg  # lists the known ones


# ---------------------------------------------------------------- architecture grids


def test_parse_arch_grid_ranges():
    assert parse_arch_grid("L=0..5,h=32..256") == {"L": [0, 1, 2, 3, 4, 5], "h": [32, 64, 128, 256]}


def test_parse_arch_grid_lists():
    assert parse_arch_grid("h=32,48,64") == {"h": [32, 48, 64]}
    assert parse_arch_grid("L=1,2,h=32,48,64") == {"L": [1, 2], "h": [32, 48, 64]}
    assert parse_arch_grid("L=1,2;h=32..128") == {"L": [1, 2], "h": [32, 64, 128]}
    assert parse_arch_grid("h=32..100") == {"h": [32, 64]}  # doubling stops at the bound


@pytest.mark.parametrize(
    "text", ["L=5..0", "q=1", "L=a", "", "L=", "h=0..256", "L=-1", "L=1,L=2", "h", "L=1..", "=3"]
)
def test_malformed_arch_grid_raises(text):
    with pytest.raises(InvalidSpecError):
        parse_arch_grid(text)


def test_grid_distributions_paper_rows():
    grid = parse_arch_grid("L=0..1,h=32..64")
    plain = grid_distributions(grid, LearnerSpec(act="linear"))
    paper = grid_distributions(grid, LearnerSpec(act="linear"), paper_rows=True)
    assert [(L, h) for L, h, _ in plain] == [(0, 32), (0, 64), (1, 32), (1, 64)]
    g = torch.Generator()
    assert [d.sample(1, g)[0].L for _, _, d in plain] == [0, 0, 1, 1]
    assert [d.sample(1, g)[0].L for _, _, d in paper] == [1, 1, 2, 2]  # row L has L + 1 hidden layers
    assert all(d.sample(1, g)[0].act == "linear" for _, _, d in paper)


# ---------------------------------------------------------------- batched learners: padding is exact

IN, OUT, K = 8, 4, 5
MIXED = [
    LearnerSpec(L=2, h=64),
    LearnerSpec(L=2, h=17),
    LearnerSpec(L=1, h=100, act="relu"),
    LearnerSpec(L=2, h=40, init="xavier"),
    LearnerSpec(L=0),
    LearnerSpec(L=3, h=24, act="linear"),
    LearnerSpec(L=2, h=33, gain=1.0),
    LearnerSpec(L=3, h=9, act="linear"),
    LearnerSpec(L=2, h=64),
]
_ACT = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}


def _data(seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(K, IN, generator=g)
    y = torch.randn(K, OUT, generator=g)
    obs = torch.randn(11, IN, generator=g)
    return x, y, obs


def _sequential(single: MLPStack) -> torch.nn.Sequential:
    """A plain torch network holding a one-learner stack's weights."""
    spec = single.specs[0]
    layers = []
    for j in range(0, len(single.params), 2):
        w, b = single.params[j][0], single.params[j + 1][0]  # [in, out], [out]
        lin = torch.nn.Linear(w.shape[0], w.shape[1])
        with torch.no_grad():
            lin.weight.copy_(w.T)
            lin.bias.copy_(b)
        layers.append(lin)
        if j // 2 < spec.L and spec.act != "linear":
            layers.append(_ACT[spec.act]())
    return torch.nn.Sequential(*layers)


@pytest.mark.parametrize("max_stack", [16, 2])
def test_learner_batch_padding_is_exact(max_stack):
    x, y, obs = _data()
    lr = 0.7
    batch = LearnerBatch.init(MIXED, IN, OUT, torch.Generator().manual_seed(42), max_stack=max_stack)
    assert batch.n == len(MIXED) and sorted(batch.order.tolist()) == list(range(len(MIXED)))
    assert sorted(map(str, batch.specs)) == sorted(map(str, MIXED))
    # a depth group with several widths really is padded into one stack
    assert any(st.n > 1 and len({s.h for s in st.specs}) > 1 for st in batch.stacks)

    g = torch.Generator().manual_seed(42)  # the same generator state, consumed in the same order
    singles = [MLPStack.init([s], IN, OUT, g) for s in MIXED]

    before = batch.unsort(batch.forward(obs))
    trained = batch.trained(x, y, lr)
    after = trained.unsort(trained.forward(obs))
    assert before.shape == after.shape == (len(MIXED), 11, OUT)
    assert not torch.allclose(before, after, atol=1e-3)  # the step did something

    for i, single in enumerate(singles):
        torch.testing.assert_close(before[i], single.forward(obs)[0], rtol=0, atol=1e-5, msg=f"learner {i} {MIXED[i]}")
        torch.testing.assert_close(after[i], single.trained(x, y, lr).forward(obs)[0], rtol=0, atol=1e-5, msg=f"learner {i}")

        net = _sequential(single)
        torch.testing.assert_close(before[i], net(obs).detach(), rtol=0, atol=1e-5)
        opt = torch.optim.SGD(net.parameters(), lr=lr)
        opt.zero_grad()
        torch.nn.functional.mse_loss(net(x), y).backward()
        opt.step()
        torch.testing.assert_close(after[i], net(obs).detach(), rtol=0, atol=1e-5, msg=f"learner {i} vs nn.Sequential")


def test_padding_units_stay_zero_after_training():
    x, y, _ = _data(1)
    batch = LearnerBatch.init([LearnerSpec(L=2, h=64), LearnerSpec(L=2, h=16)], IN, OUT, torch.Generator().manual_seed(0))
    trained = batch.trained(x, y, 1.0)
    (stack,) = trained.stacks
    narrow = stack.specs.index(LearnerSpec(L=2, h=16))
    w0, b0, w1, b1, w2, _ = stack.params
    assert torch.all(w0[narrow, :, 16:] == 0) and torch.all(b0[narrow, 16:] == 0)
    assert torch.all(w1[narrow, 16:, :] == 0) and torch.all(w1[narrow, :, 16:] == 0) and torch.all(b1[narrow, 16:] == 0)
    assert torch.all(w2[narrow, 16:, :] == 0)


def test_learner_batch_per_learner_inputs():
    """A ``[n, B, in]`` input gives each learner (in stack order) its own batch."""
    _, _, obs = _data(2)
    specs = [LearnerSpec(L=1, h=8), LearnerSpec(L=2, h=8), LearnerSpec(L=1, h=12)]
    batch = LearnerBatch.init(specs, IN, OUT, torch.Generator().manual_seed(0))
    per = torch.stack([obs * (i + 1) for i in range(3)])  # in stack order
    out = batch.forward(per)
    g = torch.Generator().manual_seed(0)
    singles = [MLPStack.init([s], IN, OUT, g) for s in specs]
    for pos, orig in enumerate(batch.order.tolist()):
        torch.testing.assert_close(out[pos], singles[orig].forward(per[pos])[0], rtol=0, atol=1e-5)


# ---------------------------------------------------------------- initialisation


def _torch_layout(stack: MLPStack) -> list[torch.Tensor]:
    return [stack.params[j][0].T for j in range(0, len(stack.params), 2)]  # [out, in] per layer


def _assert_gram(w: torch.Tensor, gain: float):
    """Orthogonal with ``gain``: the Gram matrix over the smaller side is gain^2 I."""
    gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
    torch.testing.assert_close(gram, gain**2 * torch.eye(gram.shape[0]), rtol=0, atol=1e-5 * max(1.0, gain**2))


def test_orthogonal_init_gains():
    spec = LearnerSpec(L=3, h=64)
    stack = MLPStack.init([spec], IN, OUT, torch.Generator().manual_seed(0))
    ws = _torch_layout(stack)
    assert [tuple(w.shape) for w in ws] == [(64, IN), (64, 64), (64, 64), (OUT, 64)]
    for w in ws[1:-1]:  # square hidden: W W^T = 2 I
        torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(64), rtol=0, atol=1e-5)
    _assert_gram(ws[0], math.sqrt(2))  # tall first layer: W^T W = 2 I
    torch.testing.assert_close(ws[-1] @ ws[-1].T, 1e-4 * torch.eye(OUT), rtol=0, atol=1e-9)  # output: gain 0.01
    assert all(torch.all(stack.params[j] == 0) for j in range(1, len(stack.params), 2))  # biases 0


def test_orthogonal_gain_override_sets_every_layer():
    stack = MLPStack.init([LearnerSpec(L=2, h=32, gain=1.0)], IN, OUT, torch.Generator().manual_seed(0))
    for w in _torch_layout(stack):
        _assert_gram(w, 1.0)


def test_wide_hidden_layer_orthogonal():
    """Input wider than h: the first weight is wide, so W W^T = 2 I."""
    stack = MLPStack.init([LearnerSpec(L=1, h=16)], 40, OUT, torch.Generator().manual_seed(0))
    w = _torch_layout(stack)[0]
    assert w.shape == (16, 40)
    torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(16), rtol=0, atol=1e-5)


@pytest.mark.parametrize("gain, out_gain", [(None, 0.01), (1.0, 1.0)])
def test_xavier_init_scale(gain, out_gain):
    spec = LearnerSpec(L=2, h=256, init="xavier", gain=gain)
    stack = MLPStack.init([spec], 64, 32, torch.Generator().manual_seed(0))
    ws = _torch_layout(stack)
    hidden_gain = math.sqrt(2) if gain is None else gain
    w = ws[1]  # 256 x 256
    expected = hidden_gain * math.sqrt(2.0 / (256 + 256))
    assert w.std().item() == pytest.approx(expected, rel=0.03)
    assert abs(w.mean().item()) < 0.05 * expected
    gram = w @ w.T  # xavier, not orthogonal: far from a scaled identity
    assert (gram - torch.diag(torch.diagonal(gram))).abs().max() > 0.05 * torch.diagonal(gram).mean()
    out = ws[-1]  # 32 x 256
    assert out.std().item() == pytest.approx(out_gain * math.sqrt(2.0 / (256 + 32)), rel=0.05)


def test_init_is_seeded():
    a = MLPStack.init([LearnerSpec()], IN, OUT, torch.Generator().manual_seed(5))
    b = MLPStack.init([LearnerSpec()], IN, OUT, torch.Generator().manual_seed(5))
    c = MLPStack.init([LearnerSpec()], IN, OUT, torch.Generator().manual_seed(6))
    assert all(torch.equal(p, q) for p, q in zip(a.params, b.params))
    assert not torch.equal(a.params[0], c.params[0])


def test_the_stack_size_changes_no_bit_of_a_cells_scores(monkeypatch):
    """Issue 38: mixed widths are cut into stacks of at most 8 (16 before) to pad less inside a 25-learner chunk;
    zero padding adds exact zeros to every sum, so a random-h cell's scores are the same bits with either size."""
    import numpy as np

    from distillhub.api import load
    from distillhub.evaluate.core import evaluate
    from distillhub.learners.stack import LearnerBatch

    ds = load("cartpole-2d-k3")
    now = evaluate(ds, "random-h", n_learners=30, n_episodes=3, seed=2)
    init = LearnerBatch.init.__func__
    sizes = []

    def sixteen(cls, *args, **kwargs):
        batch = init(cls, *args, **{**kwargs, "max_stack": 16})
        sizes.append(max(st.n for st in batch.stacks))
        return batch

    monkeypatch.setattr(LearnerBatch, "init", classmethod(sixteen))
    before = evaluate(ds, "random-h", n_learners=30, n_episodes=3, seed=2)
    assert max(sizes) == 16  # the old layout did run
    np.testing.assert_array_equal(now.scores, before.scores)
