"""Batched learners: many MLPs of different widths and depths trained and run together.

Learners are grouped by (depth, activation); within a group, weights are stacked into one tensor
per layer, ``[n, in, out]``, zero-padded to the group's widest learner. Padding is exact: a padded
unit has zero weights in and out and a zero bias, so its activation (every activation here maps 0
to 0) is 0, its gradients are 0, and one SGD step leaves it at 0. A learner in a stack therefore
computes what the same learner built alone computes, up to float summation order.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import torch
import torch.nn.functional as F

from distillhub.learners.spec import LEAKY_RELU_SLOPE, LearnerSpec

__all__ = ["LearnerBatch", "MLPStack", "activation", "init_bias", "init_layer", "mlp_forward", "sgd_step"]

Params = tuple[torch.Tensor, ...]

_ACT = {"tanh": torch.tanh, "relu": torch.relu, "linear": None, "elu": F.elu,
        "leaky_relu": lambda h: F.leaky_relu(h, LEAKY_RELU_SLOPE)}
_ACT_INPLACE = {"tanh": torch.tanh_, "relu": torch.relu_, "elu": F.elu_,
                "leaky_relu": lambda h: F.leaky_relu_(h, LEAKY_RELU_SLOPE)}


def activation(act: str):
    """The function of a spec's ``act`` (None for ``linear``)."""
    return _ACT[act]


def mlp_forward(params: Params, x: torch.Tensor, act: str) -> torch.Tensor:
    """Run stacked MLPs. ``params`` alternates weights ``[n, in, out]`` and biases ``[n, out]``.

    ``x`` is ``[n, B, in]`` (one batch per learner) or ``[B, in]`` (shared by every learner);
    the result is ``[n, B, out]``.
    """
    fn = _ACT[act]
    last = len(params) // 2 - 1
    fast = x.dim() == 3 and not torch.is_grad_enabled()
    h = x
    for i in range(0, len(params), 2):
        if fast:  # inference: fused bias-add and in-place activation
            h = torch.baddbmm(params[i + 1].unsqueeze(1), h, params[i])
            if i // 2 < last and fn is not None:
                h = _ACT_INPLACE[act](h)
        else:
            h = torch.matmul(h, params[i]) + params[i + 1].unsqueeze(-2)
            if i // 2 < last and fn is not None:
                h = fn(h)
    return h


def mse_per_learner(out: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """MSE over all k x out elements, one value per learner (``out`` is ``[n, k, out]``)."""
    return (out - y).pow(2).mean(dim=(-2, -1))


def sgd_step(params: Params, x: torch.Tensor, y: torch.Tensor, lr: torch.Tensor | float, act: str) -> Params:
    """One plain SGD step of every stacked learner on the whole of ``(x, y)`` (docs/protocol.md#inner-training).

    Built on ``torch.func.grad``; when ``x``, ``y`` or ``lr`` require grad, the result stays
    differentiable with respect to them (PPMO backpropagates through this step).
    """

    def loss(p: Params) -> torch.Tensor:
        return mse_per_learner(mlp_forward(p, x, act), y).sum()

    grads = torch.func.grad(loss)(params)
    return tuple(p - lr * g for p, g in zip(params, grads))


def init_layer(out_dim: int, in_dim: int, spec: LearnerSpec, gain: float, generator: torch.Generator) -> torch.Tensor:
    """A ``[out, in]`` weight initialised as ``spec.init`` says (torch's nn.Linear layout)."""
    w = torch.empty(out_dim, in_dim)
    if spec.init == "orthogonal":
        torch.nn.init.orthogonal_(w, gain=gain, generator=generator)
    elif spec.init == "xavier":
        torch.nn.init.xavier_normal_(w, gain=gain, generator=generator)
    elif spec.init == "kaiming":
        torch.nn.init.normal_(w, 0.0, gain / math.sqrt(in_dim), generator=generator)
    else:  # default: exactly nn.Linear.reset_parameters' weight, times the gain
        torch.nn.init.kaiming_uniform_(w, a=math.sqrt(5), generator=generator)
        if gain != 1.0:
            w.mul_(gain)
    return w


def init_bias(out_dim: int, in_dim: int, spec: LearnerSpec, gain: float, generator: torch.Generator) -> torch.Tensor:
    """A ``[out]`` bias: zero, except with ``init=default`` (nn.Linear's uniform in +-1/sqrt(fan_in),
    times the gain). Drawn right after the layer's weight, as ``nn.Linear`` draws it."""
    b = torch.zeros(out_dim)
    if spec.init == "default":
        bound = 1.0 / math.sqrt(in_dim) if in_dim > 0 else 0.0
        torch.nn.init.uniform_(b, -bound, bound, generator=generator)
        if gain != 1.0:
            b.mul_(gain)
    return b


@dataclass
class MLPStack:
    """``n`` learners of equal depth and activation, widths padded to the widest."""

    specs: list[LearnerSpec]
    params: Params
    act: str

    @property
    def n(self) -> int:
        return len(self.specs)

    @classmethod
    def init(
        cls,
        specs: Sequence[LearnerSpec],
        in_dim: int,
        out_dim: int,
        generator: torch.Generator,
        *,
        device: torch.device | str = "cpu",
    ) -> MLPStack:
        depth, act = specs[0].L, specs[0].act
        if any(s.L != depth or s.act != act for s in specs):
            raise ValueError("an MLPStack holds learners of one depth and activation")
        width = max(s.h for s in specs)
        padded = [in_dim] + [width] * depth + [out_dim]
        weights = [torch.zeros(len(specs), a, b) for a, b in pairwise(padded)]
        biases = [torch.zeros(len(specs), b) for b in padded[1:]]
        for i, spec in enumerate(specs):
            real = spec.widths(in_dim, out_dim)
            for j, gain in enumerate(spec.layer_gains()):
                w = init_layer(real[j + 1], real[j], spec, gain, generator)
                weights[j][i, : real[j], : real[j + 1]] = w.T
                biases[j][i, : real[j + 1]] = init_bias(real[j + 1], real[j], spec, gain, generator)
        params: list[torch.Tensor] = []
        for w, b in zip(weights, biases):
            params += [w.to(device), b.to(device)]
        return cls(list(specs), tuple(params), act)

    def forward(self, x: torch.Tensor, params: Params | None = None) -> torch.Tensor:
        return mlp_forward(self.params if params is None else params, x, self.act)

    def trained(self, x: torch.Tensor, y: torch.Tensor, lr: torch.Tensor | float) -> MLPStack:
        return MLPStack(self.specs, sgd_step(self.params, x, y, lr, self.act), self.act)


def _group_key(spec: LearnerSpec) -> tuple[int, str]:
    return (spec.L, spec.act)


@dataclass
class LearnerBatch:
    """Any mix of MLP learners, stored as contiguous stacks.

    ``order[i]`` is the original position of the i-th learner in stack order; a forward pass
    takes inputs and returns outputs in stack order, and :meth:`unsort` restores the caller's order.
    (The evaluator's contract for it: :class:`distillhub.learners.protocols.Learners`.)
    """

    stacks: list[MLPStack]
    order: torch.Tensor

    @property
    def n(self) -> int:
        return int(self.order.numel())

    @property
    def specs(self) -> list[LearnerSpec]:
        return [s for st in self.stacks for s in st.specs]

    @property
    def device(self) -> torch.device:
        return self.stacks[0].params[0].device

    @property
    def param_stacks(self) -> list[Params]:
        return [st.params for st in self.stacks]

    @classmethod
    def init(
        cls,
        specs: Sequence[LearnerSpec],
        in_dim: int,
        out_dim: int,
        generator: torch.Generator,
        *,
        device: torch.device | str = "cpu",
        max_stack: int = 8,
    ) -> LearnerBatch:
        """Initialise every learner (in the order given, so seeds mean the same thing) and stack them.

        Learners with several widths in one depth group are sorted by width and cut into stacks
        of at most ``max_stack`` to keep padding small. Eight, not the 16 of before: a protocol-v2 chunk
        has 25 learners, and two stacks of a chunk's random-h widths (32..256) padded each to its widest
        cost about a third more arithmetic than four; the scores are the same bits either way (zero padding
        adds exact zeros to every sum; tested on Table 1's random-h cells).
        """
        # initialise in the caller's order so each learner's weights depend only on the generator
        single = [MLPStack.init([s], in_dim, out_dim, generator, device=device) for s in specs]
        groups: dict[tuple[int, str], list[int]] = defaultdict(list)
        for i, s in enumerate(specs):
            groups[_group_key(s)].append(i)
        stacks, order = [], []
        for key in sorted(groups):
            idx = groups[key]
            if len({specs[i].h for i in idx}) == 1:
                chunks = [idx]
            else:
                idx = sorted(idx, key=lambda i: (specs[i].h, i))
                chunks = [idx[j : j + max_stack] for j in range(0, len(idx), max_stack)]
            for chunk in chunks:
                stacks.append(_concat([single[i] for i in chunk]))
                order += chunk
        return cls(stacks, torch.tensor(order, dtype=torch.long))

    def slices(self) -> list[slice]:
        out, start = [], 0
        for st in self.stacks:
            out.append(slice(start, start + st.n))
            start += st.n
        return out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` is ``[n, B, in]`` in stack order, or ``[B, in]`` shared; returns ``[n, B, out]``."""
        outs = []
        for st, sl in zip(self.stacks, self.slices()):
            outs.append(st.forward(x if x.dim() == 2 else x[sl]))
        return torch.cat(outs, dim=0)

    def trained(self, x: torch.Tensor, y: torch.Tensor, lr: torch.Tensor | float) -> LearnerBatch:
        """Every learner after one SGD step on ``(x, y)`` with learning rate ``lr``."""
        return LearnerBatch([st.trained(x, y, lr) for st in self.stacks], self.order)

    def unsort(self, values: torch.Tensor) -> torch.Tensor:
        """Reorder a per-learner tensor from stack order back to the caller's order."""
        out = torch.empty_like(values)
        out[self.order.to(values.device)] = values
        return out

    def cast(self, dtype: torch.dtype) -> LearnerBatch:
        """These learners for inference in ``dtype``: the batch itself in its own dtype (float32). MLP
        learners play in float32 only (their families' ``precisions``), so any other dtype is refused."""
        own = self.stacks[0].params[0].dtype
        if dtype != own:
            raise ValueError(f"MLP learners play in {own}, not {dtype} (bfloat16 play is for the Atari CNN)")
        return self


def _concat(stacks: list[MLPStack]) -> MLPStack:
    width = max(max(s.h for s in st.specs) for st in stacks)
    params = []
    for j, p in enumerate(stacks[0].params):
        parts = []
        for st in stacks:
            q = st.params[j]
            pad = []
            # weights [1, in, out]: pad hidden dims to width; biases [1, out]
            if q.dim() == 3:
                is_first, is_last = j == 0, j == len(stacks[0].params) - 2
                pad = [0, 0 if is_last else width - q.shape[2], 0, 0 if is_first else width - q.shape[1]]
            else:
                is_last = j == len(stacks[0].params) - 1
                pad = [0, 0 if is_last else width - q.shape[1]]
            parts.append(torch.nn.functional.pad(q, pad))
        params.append(torch.cat(parts, dim=0))
    return MLPStack([s for st in stacks for s in st.specs], tuple(params), stacks[0].act)
