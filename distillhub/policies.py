"""What PPMO and PPO need to know about a task's policy: how learners are sampled and trained
one step on the (differentiable) dataset, how their outputs become actions, and the critic.

Three learner families, one interface:

- ``MLPLearner``: alpha_c on N-D cart-pole; logits, categorical actions.
- ``GaussianLearner``: the MLP family for the action mean plus a state-independent log-std
  (initialised to 0), trained on ``MSE(mean(x), y) + MSE(log_std, y_logstd)``; actions from
  Normal(mean, exp(log_std)), clipped to the bounds by the environment.
- ``CNNLearner``: alpha_a on Atari above an encoder of ``level`` layers; the encoder is part of
  the distilled data (optimised by the outer loss, shipped with the dataset).

The distilled data is a :class:`DistilledData`: ``x``, ``y``, ``inner_lr`` and, where the task
needs them, ``y_logstd`` and the encoder's weights, all ``nn.Parameter`` leaves of one optimiser.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

from distillhub.learners.sampling import sample_actions
from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import MLPStack, mlp_forward, sgd_step
from distillhub.tasks import Task

__all__ = [
    "CNNLearner",
    "DistilledData",
    "EncoderCritic",
    "GaussianLearner",
    "MLPLearner",
    "Policy",
    "categorical",
    "gaussian",
    "make_critic",
    "mlp_critic",
    "policy_for",
]

Params = tuple[torch.Tensor, ...]
LOG_2PI = math.log(2 * math.pi)


# ---------------------------------------------------------------------------------------- actions
class Categorical:
    """Discrete actions from logits; probabilities by log-softmax."""

    continuous = False

    @staticmethod
    def sample(out: torch.Tensor, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        action = sample_actions(out, g)
        return action, torch.log_softmax(out, -1).gather(-1, action[:, None]).squeeze(-1)

    @staticmethod
    def log_prob_entropy(out: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logp_all = torch.log_softmax(out, -1)
        logp = logp_all.gather(-1, actions[:, None]).squeeze(-1)
        return logp, -(logp_all.exp() * logp_all).sum(-1).mean()


class Gaussian:
    """Continuous actions: ``out`` is ``(mean [B, A], log_std [A])``; the log-probability sums the
    action dimensions and is taken of the unclipped sample."""

    continuous = True

    @staticmethod
    def sample(out, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = out
        action = mean + log_std.exp() * torch.randn(mean.shape, generator=g, device=mean.device)
        return action, Gaussian._logp(mean, log_std, action)

    @staticmethod
    def _logp(mean, log_std, action):
        return (-0.5 * ((action - mean) / log_std.exp()).pow(2) - log_std - 0.5 * LOG_2PI).sum(-1)

    @staticmethod
    def log_prob_entropy(out, actions):
        mean, log_std = out
        entropy = (0.5 + 0.5 * LOG_2PI + log_std).sum()
        return Gaussian._logp(mean, log_std, actions), entropy


categorical, gaussian = Categorical(), Gaussian()
Policy = Categorical | Gaussian


# ---------------------------------------------------------------------------------------- data
@dataclass
class DistilledData:
    """The learnable dataset; ``encoder`` maps ``encoder.<layer>.<weight|bias>`` to parameters."""

    x: nn.Parameter
    y: nn.Parameter
    inner_lr: nn.Parameter
    y_logstd: nn.Parameter | None = None
    encoder: dict[str, nn.Parameter] = field(default_factory=dict)

    def parameters(self) -> list[nn.Parameter]:
        extra = [self.y_logstd] if self.y_logstd is not None else []
        return [self.x, self.y, self.inner_lr, *extra, *self.encoder.values()]

    def tensors(self) -> dict[str, torch.Tensor]:
        """Detached CPU copies keyed by their artifact names (what datasets, snapshots and checkpoints hold,
        wherever the parameters live)."""
        out = {"x": self.x, "y": self.y, "inner_lr": self.inner_lr}
        if self.y_logstd is not None:
            out["y_logstd"] = self.y_logstd
        out.update(self.encoder)
        return {k: v.detach().cpu().clone() for k, v in out.items()}

    def to(self, device: str | torch.device) -> DistilledData:
        """The data with its parameters on ``device``: itself where they are there already, else new leaves
        (so build the optimiser, and anything holding the encoder, after moving)."""
        dev = torch.device(device)
        if all(p.device == dev for p in self.parameters()):
            return self

        def move(p: nn.Parameter) -> nn.Parameter:
            return nn.Parameter(p.detach().to(dev))

        return DistilledData(move(self.x), move(self.y), move(self.inner_lr),
                             None if self.y_logstd is None else move(self.y_logstd),
                             {k: move(v) for k, v in self.encoder.items()})

    def load(self, tensors: dict[str, torch.Tensor]) -> None:
        with torch.no_grad():
            for name, p in [("x", self.x), ("y", self.y), ("inner_lr", self.inner_lr),
                            ("y_logstd", self.y_logstd), *self.encoder.items()]:
                if p is not None:
                    p.copy_(tensors[name])


# ---------------------------------------------------------------------------------------- learners
class MLPLearner:
    """alpha_c (or any MLP spec) with logits as outputs."""

    policy: Policy = categorical

    def __init__(self, task: Task) -> None:
        self.task = task

    def init(self, spec: LearnerSpec, g: torch.Generator) -> Params:
        return MLPStack.init([spec], self.task.obs_dim, self.task.n_actions, g).params

    def train(self, theta0: Params, data: DistilledData, spec: LearnerSpec) -> Params:
        return sgd_step(theta0, data.x, data.y, data.inner_lr, spec.act)

    def forward(self, theta: Params, obs: torch.Tensor, spec: LearnerSpec, data: DistilledData | None):
        return mlp_forward(theta, obs.unsqueeze(0), spec.act).squeeze(0)


class GaussianLearner(MLPLearner):
    """MLP action mean plus a state-independent log-std initialised to 0 (the last entry of theta)."""

    policy: Policy = gaussian

    def init(self, spec: LearnerSpec, g: torch.Generator) -> Params:
        return (*super().init(spec, g), torch.zeros(1, self.task.n_actions))

    def train(self, theta0: Params, data: DistilledData, spec: LearnerSpec) -> Params:
        *mlp, log_std = theta0
        y_logstd = data.y_logstd
        if y_logstd is None:
            raise ValueError("a Gaussian learner trains on a dataset with y_logstd (continuous control)")
        # d/d log_std of MSE(log_std, y_logstd) = 2 (log_std - y_logstd) / A
        log_std = log_std - data.inner_lr * 2.0 * (log_std - y_logstd) / y_logstd.numel()
        return (*sgd_step(tuple(mlp), data.x, data.y, data.inner_lr, spec.act), log_std)

    def forward(self, theta: Params, obs: torch.Tensor, spec: LearnerSpec, data: DistilledData | None):
        *mlp, log_std = theta
        return mlp_forward(tuple(mlp), obs.unsqueeze(0), spec.act).squeeze(0), log_std.reshape(-1)


class CNNLearner:
    """alpha_a above the learnable encoder of ``level`` layers."""

    policy: Policy = categorical

    def __init__(self, task: Task, level: int) -> None:
        self.task, self.level = task, level

    def init(self, spec: LearnerSpec, g: torch.Generator) -> Params:
        from distillhub.learners.cnn import CNNBatch

        return CNNBatch.init([spec], self.task.n_actions, g, level=self.level).params

    def train(self, theta0: Params, data: DistilledData, spec: LearnerSpec) -> Params:
        from distillhub.learners.cnn import cnn_learner_forward, encoder_forward

        h = encoder_forward(data.encoder, data.x, self.level)

        def loss(p: Params) -> torch.Tensor:
            return (cnn_learner_forward(p, h, self.level, shared=True) - data.y).pow(2).mean(dim=(-2, -1)).sum()

        grads = torch.func.grad(loss)(theta0)
        return tuple(p - data.inner_lr * gr for p, gr in zip(theta0, grads))

    def encode(self, obs: torch.Tensor, data: DistilledData | None) -> torch.Tensor:
        """The distilled encoder's features of ``obs`` (the frames themselves at level 0, where PPO plays
        with no distilled data)."""
        from distillhub.learners.cnn import encoder_forward

        if not self.level:
            return obs
        if data is None:
            raise ValueError(f"a CNN learner above an encoder of {self.level} layers needs the distilled encoder")
        return encoder_forward(data.encoder, obs, self.level)

    def head(self, theta: Params, h: torch.Tensor) -> torch.Tensor:
        """The learner's logits from encoder features ``h``."""
        from distillhub.learners.cnn import cnn_learner_forward

        return cnn_learner_forward(theta, h, self.level, shared=True).squeeze(0)

    def forward(self, theta: Params, obs: torch.Tensor, spec: LearnerSpec, data: DistilledData | None):
        return self.head(theta, self.encode(obs, data))


def policy_for(task: Task, level: int = 0) -> MLPLearner | GaussianLearner | CNNLearner:
    """How PPMO and PPO sample, train and run ``task``'s learners (its family decides)."""
    return task.impl.policy_learner(task, level)


def init_encoder(level: int, g: torch.Generator) -> dict[str, nn.Parameter]:
    """Layers ``[0, level)`` of alpha_a, orthogonal with gain sqrt(2), biases 0, as parameters."""
    from distillhub.learners.cnn import CONVS

    shapes = [(c_out, c_in, k, k) for c_in, c_out, k, _ in CONVS] + [(512, 3136)]
    out: dict[str, nn.Parameter] = {}
    for i in range(level):
        name = f"conv{i}" if i < 3 else f"fc{i - 3}"
        w = torch.empty(shapes[i])
        nn.init.orthogonal_(w.reshape(shapes[i][0], -1), gain=math.sqrt(2), generator=g)
        out[f"encoder.{name}.weight"] = nn.Parameter(w)
        out[f"encoder.{name}.bias"] = nn.Parameter(torch.zeros(shapes[i][0]))
    return out


# ---------------------------------------------------------------------------------------- critic
class NatureCNN(nn.Module):
    """alpha_a-shaped value network on ``[B, 4, 84, 84]`` frames."""

    def __init__(self, out: int, g: torch.Generator, *, out_gain: float = 1.0) -> None:
        super().__init__()
        self.convs = nn.ModuleList([nn.Conv2d(4, 32, 8, 4), nn.Conv2d(32, 64, 4, 2), nn.Conv2d(64, 64, 3, 1)])
        self.fc = nn.Linear(3136, 512)
        self.head = nn.Linear(512, out)
        with torch.no_grad():
            for m in [*self.convs, self.fc, self.head]:
                nn.init.orthogonal_(m.weight, gain=out_gain if m is self.head else math.sqrt(2), generator=g)
                m.bias.zero_()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        from distillhub.learners.cnn import training_layout

        for conv in self.convs:
            x = F.relu(conv(training_layout(x)))
        return self.head(F.relu(self.fc(x.flatten(1))))


class EncoderCritic(nn.Module):
    """The value network as alpha_a's layers ``[level, 5)`` with one output (gain 1.0, hidden layers
    orthogonal with gain sqrt(2)) above the *distilled encoder*, the shared trunk of CleanRL's Atari PPO:
    the value loss and the policy loss train the encoder together (PPMO adds them into one backward
    pass), and the critic's own convolutions, the largest single cost of an Atari meta-epoch on a CPU,
    are gone. The encoder belongs to the dataset (and its checkpoint); only the head is this module's."""

    def __init__(self, encoder: dict[str, nn.Parameter], level: int, g: torch.Generator) -> None:
        from distillhub.learners.cnn import N_LAYERS, layer_shapes

        super().__init__()
        if not 1 <= level < N_LAYERS:
            raise ValueError(f"an encoder critic needs an encoder level in 1..4, got {level}")
        self.level = level
        self._encoder = encoder  # not registered: DistilledData owns, optimises and saves it
        params = []
        layers = layer_shapes(1)[level:]
        for i, (kind, shape) in enumerate(layers):
            w = torch.empty(shape[0], math.prod(shape[1:]))
            nn.init.orthogonal_(w, gain=1.0 if i == len(layers) - 1 else math.sqrt(2), generator=g)
            w = w.reshape(shape) if kind == "conv" else w.T
            params += [nn.Parameter(w.unsqueeze(0).contiguous()), nn.Parameter(torch.zeros(1, shape[0]))]
        self.params = nn.ParameterList(params)

    def head(self, h: torch.Tensor) -> torch.Tensor:
        """Values ``[B, 1]`` from the encoder's features ``h``."""
        from distillhub.learners.cnn import cnn_learner_forward

        return cnn_learner_forward(tuple(self.params), h, self.level, shared=True).squeeze(0)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        from distillhub.learners.cnn import encoder_forward

        return self.head(encoder_forward(self._encoder, obs, self.level))


def mlp_critic(obs_dim: int, generator: torch.Generator, *, h: int = 64, L: int = 2) -> nn.Sequential:
    """The alpha_c-shaped value network: tanh MLP, orthogonal init, output gain 1.0."""
    widths = [obs_dim] + [h] * L + [1]
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(pairwise(widths)):
        lin = nn.Linear(a, b)
        last = i == len(widths) - 2
        with torch.no_grad():
            nn.init.orthogonal_(lin.weight, gain=1.0 if last else math.sqrt(2), generator=generator)
            lin.bias.zero_()
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def make_critic(task: Task, g: torch.Generator) -> nn.Module:
    """The critic: the alpha_c / alpha_a shape with one output of gain 1.0 (its family decides)."""
    return task.impl.critic(task, g)
