"""The meta-gradient through the inner SGD step, checked against central finite differences."""

import torch

from distillhub.distill.common import clipped_surrogate
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward, sgd_step
from distillhub.policies import categorical


def _outer_loss(theta0, x, y, lr, obs, actions, old_logp, adv, act):
    theta = sgd_step(theta0, x, y, lr, act)
    logits = mlp_forward(theta, obs.unsqueeze(0), act).squeeze(0)
    logp, entropy = categorical.log_prob_entropy(logits, actions)
    loss, _ = clipped_surrogate(logp, old_logp, adv, entropy, clip=0.2, ent_coef=0.01)
    return loss


def test_meta_gradient_matches_finite_differences():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(3)
    spec = LearnerSpec(L=2, h=16)
    theta0 = tuple(p.double() for p in MLPStack.init([spec], 8, 4, g).params)
    x = torch.randn(3, 8, dtype=torch.float64, generator=g).requires_grad_()
    y = torch.randn(3, 4, dtype=torch.float64, generator=g).requires_grad_()
    lr = torch.tensor(0.7, dtype=torch.float64, requires_grad=True)
    obs = torch.randn(64, 8, dtype=torch.float64, generator=g)
    actions = torch.randint(0, 4, (64,), generator=g)
    adv = torch.randn(64, dtype=torch.float64, generator=g)
    with torch.no_grad():  # behaviour policy: the same learner trained on a perturbed dataset
        beh = mlp_forward(sgd_step(theta0, x + 0.05, y, lr, "tanh"), obs.unsqueeze(0), "tanh").squeeze(0)
        old_logp = torch.log_softmax(beh, -1).gather(-1, actions[:, None]).squeeze(-1)
    args = (obs, actions, old_logp, adv, "tanh")
    loss = _outer_loss(theta0, x, y, lr, *args)
    gx, gy, glr = torch.autograd.grad(loss, (x, y, lr))
    assert gx.abs().max() > 1e-6 and gy.abs().max() > 1e-6, "meta-gradient vanished: the test would be vacuous"

    def at(tensor, i, delta):
        """The outer loss with entry ``i`` of ``tensor`` (one of x, y, lr) moved by ``delta``."""
        t = tensor.detach().reshape(-1).clone()
        t[i] += delta
        t = t.reshape(tensor.shape)
        xs, ys, ls = (t if tensor is x else x.detach(), t if tensor is y else y.detach(),
                      t if tensor is lr else lr.detach())
        return float(_outer_loss(theta0, xs, ys, ls, *args))

    eps = 1e-6
    for tensor, grad in ((x, gx), (y, gy), (lr, glr)):
        for i in range(tensor.numel()):
            fd = (at(tensor, i, eps) - at(tensor, i, -eps)) / (2 * eps)
            assert abs(fd - float(grad.reshape(-1)[i])) < 1e-6 + 1e-4 * abs(fd), (tensor.shape, i)


def test_inner_step_is_one_plain_sgd_step_on_mean_mse():
    g = torch.Generator().manual_seed(0)
    spec = LearnerSpec(L=1, h=8)
    theta0 = MLPStack.init([spec], 4, 2, g).params
    x, y = torch.randn(5, 4, generator=g), torch.randn(5, 2, generator=g)
    net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 2))
    with torch.no_grad():
        net[0].weight.copy_(theta0[0][0].T); net[0].bias.copy_(theta0[1][0])
        net[2].weight.copy_(theta0[2][0].T); net[2].bias.copy_(theta0[3][0])
    opt = torch.optim.SGD(net.parameters(), lr=0.3)
    torch.nn.functional.mse_loss(net(x), y).backward()
    opt.step()
    theta1 = sgd_step(theta0, x, y, 0.3, "tanh")
    torch.testing.assert_close(theta1[0][0].T, net[0].weight.detach())
    torch.testing.assert_close(theta1[2][0].T, net[2].weight.detach())
    torch.testing.assert_close(theta1[3][0], net[2].bias.detach())


def _check_fd(loss_fn, tensors: dict, grads: dict, *, coords: int | None = None, seed: int = 0, eps: float = 1e-6):
    """Central finite differences of ``loss_fn(tensors)`` at ``coords`` random entries of each tensor
    (all entries when None) against the autograd gradients."""
    def at(name, i, delta):
        """``loss_fn`` with entry ``i`` of ``tensors[name]`` moved by ``delta``."""
        tensor = tensors[name]
        t = tensor.detach().reshape(-1).clone()
        t[i] += delta
        return float(loss_fn({**{k: v.detach() for k, v in tensors.items()}, name: t.reshape(tensor.shape)}))

    g = torch.Generator().manual_seed(seed)
    for name, tensor in tensors.items():
        grad = grads[name].reshape(-1)
        n = tensor.numel()
        idx = range(n) if coords is None or n <= coords else torch.randperm(n, generator=g)[:coords].tolist()
        for i in idx:
            fd = (at(name, i, eps) - at(name, i, -eps)) / (2 * eps)
            assert abs(fd - float(grad[i])) < 1e-6 + 1e-4 * abs(fd), (name, i, fd, float(grad[i]))


def test_continuous_meta_gradient_mean_and_log_std_paths():
    """PPMO's Gaussian path (the code distillation runs): one SGD step on MSE(mean(x), y) +
    MSE(log_std, y_logstd), then PPO's clipped loss on Normal(mean, exp(log_std)) log-probabilities."""
    from distillhub.distill.common import clipped_surrogate
    from distillhub.families.mujoco import mujoco_task
    from distillhub.policies import DistilledData, GaussianLearner

    task = mujoco_task("Hopper")  # 11 observations, 3 actions
    learner = GaussianLearner(task)
    g = torch.Generator().manual_seed(5)
    spec = LearnerSpec(L=2, h=16)
    theta0 = tuple(p.double() for p in learner.init(spec, g))
    obs = torch.randn(48, 11, dtype=torch.float64, generator=g)
    actions = torch.randn(48, 3, dtype=torch.float64, generator=g)
    adv = torch.randn(48, dtype=torch.float64, generator=g)
    tensors = {"x": torch.randn(4, 11, dtype=torch.float64, generator=g), "y": torch.randn(4, 3, dtype=torch.float64, generator=g),
               "inner_lr": torch.tensor(0.6, dtype=torch.float64), "y_logstd": torch.randn(1, 3, dtype=torch.float64, generator=g)}

    def loss_fn(t, old_logp=None):
        data = DistilledData(t["x"], t["y"], t["inner_lr"], t["y_logstd"])
        out = learner.forward(learner.train(theta0, data, spec), obs, spec, data)
        logp, ent = learner.policy.log_prob_entropy(out, actions)
        return clipped_surrogate(logp, old_logp if old_logp is not None else OLD, adv, ent, clip=0.2, ent_coef=0.01)[0]

    with torch.no_grad():  # behaviour policy: a perturbed dataset, so the ratio is not 1 everywhere
        data = DistilledData(tensors["x"] + 0.05, tensors["y"], tensors["inner_lr"], tensors["y_logstd"] + 0.1)
        OLD = learner.policy.log_prob_entropy(learner.forward(learner.train(theta0, data, spec), obs, spec, data), actions)[0]
    leaves = {k: v.clone().requires_grad_() for k, v in tensors.items()}
    loss = loss_fn(leaves)
    grads = dict(zip(leaves, torch.autograd.grad(loss, list(leaves.values()))))
    assert grads["y_logstd"].abs().min() > 1e-6 and grads["y"].abs().max() > 1e-6, "a path carries no gradient"
    _check_fd(loss_fn, tensors, grads)


def test_atari_meta_gradient_into_dataset_and_encoder():
    """Encoder rollback (Algorithm 2) at level 2: the learner (conv2, fc0, fc1) trains one step on
    encoder(x); the outer PPO loss reaches x, y, inner_lr and the encoder's two conv layers."""
    from distillhub.distill.common import clipped_surrogate
    from distillhub.families.atari import atari_task
    from distillhub.policies import CNNLearner, DistilledData, init_encoder

    task = atari_task("Pong")
    learner = CNNLearner(task, level=2)
    g = torch.Generator().manual_seed(2)
    spec = LearnerSpec()
    theta0 = tuple(p.double() for p in learner.init(spec, g))
    enc = {k: v.detach().double() for k, v in init_encoder(2, g).items()}
    obs = torch.rand(6, 4, 84, 84, dtype=torch.float64, generator=g)
    actions = torch.randint(0, 6, (6,), generator=g)
    adv = torch.randn(6, dtype=torch.float64, generator=g)
    tensors = {"x": torch.rand(2, 4, 84, 84, dtype=torch.float64, generator=g),
               "y": torch.randn(2, 6, dtype=torch.float64, generator=g), "inner_lr": torch.tensor(2.0, dtype=torch.float64),
               **{k: v + 0.01 * torch.randn(v.shape, dtype=torch.float64, generator=g) for k, v in enc.items()}}

    def data_of(t):
        return DistilledData(t["x"], t["y"], t["inner_lr"], None, {k: v for k, v in t.items() if k.startswith("encoder.")})

    def loss_fn(t):
        data = data_of(t)
        logp, ent = learner.policy.log_prob_entropy(learner.forward(learner.train(theta0, data, spec), obs, spec, data), actions)
        return clipped_surrogate(logp, OLD, adv, ent, clip=0.2, ent_coef=0.01)[0]

    with torch.no_grad():
        data = data_of({**tensors, "y": tensors["y"] + 0.3})
        OLD = learner.policy.log_prob_entropy(learner.forward(learner.train(theta0, data, spec), obs, spec, data), actions)[0]
    leaves = {k: v.clone().requires_grad_() for k, v in tensors.items()}
    grads = dict(zip(leaves, torch.autograd.grad(loss_fn(leaves), list(leaves.values()))))
    for name in ("x", "encoder.conv0.weight", "encoder.conv1.bias"):
        assert grads[name].abs().max() > 1e-8, f"no meta-gradient reaches {name}"
    _check_fd(loss_fn, tensors, grads, coords=6)
