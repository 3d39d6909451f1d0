"""alpha_a, the paper's Atari learner (Nature CNN), batched across learners, with an encoder split.

Layers: conv 4->32 8x8/4, ReLU; conv 32->64 4x4/2, ReLU; conv 64->64 3x3/1, ReLU; flatten (3136);
linear 3136->512, ReLU; linear 512->A. Encoder level ``l`` makes layers ``[0, l)`` a shared,
frozen encoder (stored in the dataset as ``encoder.conv<i>.*`` / ``encoder.fc<i>.*``) and
layers ``[l, 5)`` the learner sampled fresh each time. Many learners run in one pass through
grouped convolutions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from distillhub.learners.spec import LearnerSpec
from distillhub.learners.stack import activation, init_bias, init_layer

__all__ = ["N_LAYERS", "CNNBatch", "cnn_learner_forward", "encoder_forward", "encoder_keys", "training_layout"]

N_LAYERS = 5
CONVS = [(4, 32, 8, 4), (32, 64, 4, 2), (64, 64, 3, 1)]  # in, out, kernel, stride
CHANNELS_LAST = True  # benchmarks/bench_atari_train.py turns it off for its "float32-nchw" rows


def training_layout(x: torch.Tensor) -> torch.Tensor:
    """Frames or feature maps ``[B, C, H, W]`` for a float32 convolution that autograd differentiates on
    the CPU, in channels-last layout: oneDNN's float32 forward and backward kernels of the Nature CNN run
    1.4-1.8x faster on 256-frame minibatches in it (``benchmarks/bench_atari_train.py --ceiling``). The
    values are the same convolution's, summed in another order. bfloat16 autocast gains nothing from it,
    and inference (rollouts, evaluation) and other devices keep the default layout."""
    if (CHANNELS_LAST and x.dim() == 4 and x.dtype == torch.float32 and x.device.type == "cpu"
            and torch.is_grad_enabled() and not torch.is_autocast_enabled("cpu")):
        return x.contiguous(memory_format=torch.channels_last)
    return x


def encoder_keys(level: int) -> list[str]:
    keys = []
    for i in range(level):
        name = f"conv{i}" if i < 3 else f"fc{i - 3}"
        keys += [f"encoder.{name}.weight", f"encoder.{name}.bias"]
    return keys


def encoder_forward(enc: Mapping[str, torch.Tensor], x: torch.Tensor, level: int) -> torch.Tensor:
    """The frozen shared encoder on ``[N, 4, 84, 84]`` frames (the identity at level 0)."""
    h = x
    for i in range(level):
        if i < 3:
            h = F.relu(F.conv2d(training_layout(h), enc[f"encoder.conv{i}.weight"], enc[f"encoder.conv{i}.bias"],
                                stride=CONVS[i][3]))
        else:
            if h.dim() == 4:
                h = h.flatten(1)
            h = F.relu(h @ enc[f"encoder.fc{i - 3}.weight"].T + enc[f"encoder.fc{i - 3}.bias"])
    return h


def cnn_learner_forward(params: tuple[torch.Tensor, ...], h: torch.Tensor, level: int, *, shared: bool,
                        act: str = "relu") -> torch.Tensor:
    """Layers ``[level, 5)`` of ``n`` learners. ``h`` is the encoder's output, shared by every learner
    (``[B, ...]``) or one batch per learner (``[n, B, ...]``). Returns logits ``[n, B, A]``. ``act`` follows
    every layer but the last (alpha_a: ReLU; other activations are ``nature_cnn`` learner variants)."""
    return _layers(params, h, level, shared, _conv, _matmul, act)


def _conv(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, layer: int, groups: int) -> torch.Tensor:
    return F.conv2d(training_layout(x), w.reshape(-1, *w.shape[2:]), b.reshape(-1), stride=CONVS[layer][3],
                    groups=groups)


def _matmul(h: torch.Tensor, w: torch.Tensor, b: torch.Tensor, layer: int) -> torch.Tensor:
    return torch.matmul(h, w) + b.unsqueeze(-2)


def _layers(params: tuple[torch.Tensor, ...], h: torch.Tensor, level: int, shared: bool, conv, linear,
            act: str = "relu") -> torch.Tensor:
    """The body of ``cnn_learner_forward`` with its convolution and linear layers passed in."""
    fn = activation(act) or (lambda v: v)
    n = params[0].shape[0]
    j = 0
    layer = level
    if layer < 3:  # convolutions, kept as [B, n*C, H, W] between layers
        if shared:
            x = conv(h, params[0], params[1], layer, 1)
        else:
            B = h.shape[1]
            x = conv(h.transpose(0, 1).reshape(B, n * h.shape[2], *h.shape[3:]), params[0], params[1], layer, n)
        x = fn(x)
        j, layer = 2, layer + 1
        while layer < 3:
            x = fn(conv(x, params[j], params[j + 1], layer, n))
            j, layer = j + 2, layer + 1
        B = x.shape[0]
        h = x.reshape(B, n, -1).transpose(0, 1)  # [n, B, 3136]
        shared = False
    elif h.dim() == 4 or (not shared and h.dim() == 5):
        h = h.flatten(-3)
    while layer < N_LAYERS:
        h = linear(h, params[j], params[j + 1], layer)
        if layer < N_LAYERS - 1:
            h = fn(h)
        j, layer = j + 2, layer + 1
    return h


def _infer(params: tuple[torch.Tensor, ...], h: torch.Tensor, level: int, *, shared: bool,
           act: str = "relu") -> torch.Tensor:
    """``cnn_learner_forward`` for inference on the CPU, faster with one frame per learner (16
    learners: about 12 instead of 16 ms on one core of the 2-core benchmark machine): the same logits
    up to the order of float additions (``_fast_conv``, ``_sparse_linear``)."""
    return _layers(params, h, level, shared, _fast_conv, _sparse_linear, act)


def _fast_conv(x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, layer: int, groups: int) -> torch.Tensor:
    """``_conv``, the 8x8 first layer on channels-last frames: oneDNN's faster kernel for it (1.2 to
    2x in our measurements, the same values), the result handed on in the default layout
    (channels-last made the later layers slower and changed their values). In bfloat16 both layouts
    run equally fast, so the two layout conversions would only cost time: it stays as it is."""
    if layer or x.dtype == torch.bfloat16:
        return _conv(x, w, b, layer, groups)
    return _conv(x.contiguous(memory_format=torch.channels_last), w, b, layer, groups).contiguous()


def _sparse_linear(h: torch.Tensor, w: torch.Tensor, b: torch.Tensor, layer: int) -> torch.Tensor:
    """``_matmul``; for the 3136 -> 512 layer with one frame per learner, only the rows of ``w`` that
    meet a nonzero of ``h``. That product is bound by reading ``w`` (6.4 MB per learner); ``h`` follows
    a ReLU, so about half its entries are exactly zero and a weighted gather of the other rows
    (``embedding_bag``, one bag per learner) reads half the memory: the same sum, added in another
    order. The choice depends on shapes only, so a learner's logits do not depend on its batch. (Only a
    ReLU makes ``h`` sparse; with another activation the gather is still exact, just not faster.)"""
    if layer != 3 or h.dim() != 3 or h.shape[1] != 1 or not w.is_contiguous():
        return _matmul(h, w, b, layer)
    n, _, K = h.shape
    h = h.reshape(n, K)
    mask = h != 0
    flat = mask.reshape(-1).nonzero().squeeze(1)  # learner * K + k: the row of w.reshape(n * K, N)
    counts = mask.sum(1)
    offsets = torch.cumsum(counts, 0) - counts
    out = F.embedding_bag(flat, w.reshape(n * K, -1), offsets, mode="sum", per_sample_weights=h.reshape(-1)[flat])
    return (out + b).unsqueeze(1)


def layer_shapes(n_actions: int) -> list[tuple[str, tuple[int, ...]]]:
    return [("conv", (32, 4, 8, 8)), ("conv", (64, 32, 4, 4)), ("conv", (64, 64, 3, 3)),
            ("linear", (512, 3136)), ("linear", (n_actions, 512))]


@dataclass
class CNNBatch:
    """``n`` alpha_a learners above a frozen encoder of ``level`` layers (a :class:`distillhub.learners.protocols.Learners`;
    one stack, so ``order`` is the identity and :meth:`unsort` returns its input)."""

    specs: list[LearnerSpec]
    params: tuple[torch.Tensor, ...]
    level: int
    encoder: dict[str, torch.Tensor]

    @property
    def n(self) -> int:
        return len(self.specs)

    @property
    def order(self) -> torch.Tensor:
        return torch.arange(self.n)

    @property
    def device(self) -> torch.device:
        return self.params[0].device

    @property
    def param_stacks(self) -> list[tuple[torch.Tensor, ...]]:
        return [self.params]

    @property
    def act(self) -> str:
        """The activation of every learner here: a ``nature_cnn`` spec's ``act``, else alpha_a's ReLU."""
        return _act_of(self.specs)

    @classmethod
    def init(cls, specs: list[LearnerSpec], n_actions: int, generator: torch.Generator, *, level: int = 0,
             encoder: dict[str, torch.Tensor] | None = None, device="cpu") -> CNNBatch:
        _act_of(specs)  # one activation per batch
        layers = layer_shapes(n_actions)[level:]
        weights: list[list[torch.Tensor]] = [[] for _ in layers]
        biases: list[list[torch.Tensor]] = [[] for _ in layers]
        for spec in specs:
            gains = [spec.hidden_gain] * (len(layers) - 1) + [spec.output_gain]
            for i, ((kind, shape), gain) in enumerate(zip(layers, gains)):
                w = init_layer(shape[0], math.prod(shape[1:]), spec, gain, generator).reshape(shape)
                weights[i].append(w if kind == "conv" else w.T)
                biases[i].append(init_bias(shape[0], math.prod(shape[1:]), spec, gain, generator))
        params: list[torch.Tensor] = []
        for ws, bs in zip(weights, biases):
            params += [torch.stack(ws).to(device), torch.stack(bs).to(device)]
        enc = {k: v.to(device) for k, v in (encoder or {}).items()}
        return cls(list(specs), tuple(params), level, enc)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Encode frames ``[..., 4, 84, 84]`` (any leading shape) with the frozen encoder."""
        lead = x.shape[:-3]
        h = encoder_forward(self.encoder, x.reshape(-1, *x.shape[-3:]), self.level)
        return h.reshape(*lead, *h.shape[1:])

    def forward(self, x: torch.Tensor, params: tuple[torch.Tensor, ...] | None = None) -> torch.Tensor:
        """``x`` is ``[n, B, 4, 84, 84]`` (per learner) or ``[B, 4, 84, 84]`` (shared).

        On the CPU without autograd (evaluation, rollouts) this takes ``_infer``'s faster route to the
        same logits (equal up to float rounding); otherwise it is ``cnn_learner_forward``. Learners
        ``cast`` to another dtype compute in it and return float32 logits."""
        shared = x.dim() == 4
        params = self.params if params is None else params
        run = _infer if x.device.type == "cpu" and not torch.is_grad_enabled() else cnn_learner_forward
        return run(params, self.features(x.to(params[0].dtype)), self.level, shared=shared, act=self.act).float()

    def cast(self, dtype: torch.dtype) -> CNNBatch:
        """These learners for inference in ``dtype``: weights, encoder and activations. In
        ``torch.bfloat16`` the network reads half the memory and runs on the CPU's bfloat16 units
        (AMX / AVX512-BF16 where present), about 2.5x faster for 16 Centipede learners; the action
        probabilities move by a total-variation distance of about 0.0004 on average (0.0015 at most,
        measured on Centipede frames), so a sampled action differs from float32's in well under 1% of
        steps. Train first (``trained`` in float32), then cast."""
        if dtype == self.params[0].dtype:
            return self
        return CNNBatch(self.specs, tuple(p.to(dtype) for p in self.params), self.level,
                        {k: v.to(dtype) for k, v in self.encoder.items()})

    def forward_rows(self, x: torch.Tensor, rows: slice) -> torch.Tensor:
        """``forward(x_all)[rows]`` from the frames of learners ``rows`` alone, ``x`` ``[len(rows), B, 4,
        84, 84]`` (the ``policy_rows`` of ``run_episodes``); the same values, bit for bit."""
        params = tuple(p[rows] for p in self.params)
        if len(params[0]) == 1 and self.level < 3 and x.dim() == 5:  # groups=1 is another conv kernel: run two
            return self.forward(torch.cat([x, x]), tuple(torch.cat([p, p]) for p in params))[:1]
        return self.forward(x, params)

    def trained(self, x: torch.Tensor, y: torch.Tensor, lr) -> CNNBatch:
        h = self.features(x)

        def loss(p):
            out = cnn_learner_forward(p, h, self.level, shared=True, act=self.act)
            return (out - y).pow(2).mean(dim=(-2, -1)).sum()

        grads = torch.func.grad(loss)(self.params)
        return CNNBatch(self.specs, tuple(p - lr * g for p, g in zip(self.params, grads)), self.level, self.encoder)

    def unsort(self, values: torch.Tensor) -> torch.Tensor:
        return values


def _act_of(specs) -> str:
    acts = {s.act if s.family == "nature_cnn" else "relu" for s in specs}
    if len(acts) > 1:
        raise ValueError(f"a CNNBatch holds learners of one activation, got {', '.join(sorted(acts))}")
    return acts.pop() if acts else "relu"
