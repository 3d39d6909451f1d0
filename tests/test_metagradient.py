"""The meta-gradient through the inner SGD step, checked against central finite differences."""

import torch

from distillhub.distill.common import ppo_policy_loss
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward, sgd_step


def _outer_loss(theta0, x, y, lr, obs, actions, old_logp, adv, act):
    theta = sgd_step(theta0, x, y, lr, act)
    logits = mlp_forward(theta, obs.unsqueeze(0), act).squeeze(0)
    loss, _ = ppo_policy_loss(logits, actions, old_logp, adv, clip=0.2, ent_coef=0.01)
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

    eps = 1e-6
    for tensor, grad in ((x, gx), (y, gy), (lr, glr)):
        flat = tensor.detach().reshape(-1)
        for i in range(flat.numel()):
            def at(delta):
                t = flat.clone()
                t[i] += delta
                t = t.reshape(tensor.shape)
                xs, ys, ls = (t if tensor is x else x.detach(), t if tensor is y else y.detach(),
                              t if tensor is lr else lr.detach())
                return float(_outer_loss(theta0, xs, ys, ls, *args))
            fd = (at(eps) - at(-eps)) / (2 * eps)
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
