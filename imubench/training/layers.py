"""Building blocks for learned estimators, in the paper's layer pattern.

Every hidden layer is followed by batch norm, ReLU and dropout (the recipe: "all layers, except for the
outputs, were followed by BN and a ReLU", dropout 20 %). Batch norm over padded sequences uses only the real
(unpadded) samples, so the padding length of a batch never changes the statistics. Tensors are ``(B, T, F)``
or ``(B, T, S, F)`` with a ``(B, T)`` validity mask; quaternions are ``(w, x, y, z)``, segment→NWU world.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from imubench import rotations_torch as rt

#: Output width of each representation (the head predicts this many numbers per segment).
OUTPUT_WIDTH = {"quat": 4, "6d": 6, "euler": 3}


class MaskedBatchNorm(nn.Module):
    """``BatchNorm1d`` over the last axis of ``(B, T, ..., F)``, with training statistics from valid samples only."""

    def __init__(self, features: int):
        super().__init__()
        self.bn = nn.BatchNorm1d(features)

    def forward(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        flat = x.reshape(-1, x.shape[-1])
        if not self.training or valid is None or bool(valid.all()):
            return self.bn(flat).reshape(x.shape)
        mask = valid.reshape(valid.shape + (1,) * (x.dim() - 1 - valid.dim())).expand(x.shape[:-1]).reshape(-1)
        out = torch.zeros_like(flat)
        out[mask] = self.bn(flat[mask])
        return out.reshape(x.shape)


class NormAct(nn.Module):
    """Batch norm, ReLU and dropout: what follows every hidden layer."""

    def __init__(self, features: int, dropout: float):
        super().__init__()
        self.norm = MaskedBatchNorm(features)
        self.act = nn.ReLU()
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        return self.drop(self.act(self.norm(x, valid)))


class Dense(nn.Module):
    """A hidden linear layer followed by :class:`NormAct`."""

    def __init__(self, n_in: int, n_out: int, dropout: float):
        super().__init__()
        self.linear = nn.Linear(n_in, n_out)
        self.post = NormAct(n_out, dropout)

    def forward(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        return self.post(self.linear(x), valid)


class Recurrent(nn.Module):
    """Stacked single-layer LSTMs or GRUs over ``(B, T, F)``, each followed by :class:`NormAct`.

    ``forward(x, valid, state)`` returns ``(y, state)``; ``state`` is a list with one entry per layer (a tensor
    for a GRU, an ``(h, c)`` pair for an LSTM), so streaming one sample at a time equals the whole sequence.
    """

    def __init__(self, cell: str, n_in: int, hidden: int, layers: int, dropout: float):
        super().__init__()
        rnn = {"lstm": nn.LSTM, "gru": nn.GRU}[cell]
        self.rnns = nn.ModuleList(rnn(n_in if i == 0 else hidden, hidden, batch_first=True) for i in range(layers))
        self.posts = nn.ModuleList(NormAct(hidden, dropout) for _ in range(layers))

    def forward(self, x: Tensor, valid: Tensor | None = None, state: list | None = None) -> tuple[Tensor, list]:
        new_state = []
        for i, (rnn, post) in enumerate(zip(self.rnns, self.posts, strict=True)):
            x, s = rnn(x, None if state is None else state[i])
            new_state.append(s)
            x = post(x, valid)
        return x, new_state


def normalized_adjacency(parents: tuple[int, ...] | list[int]) -> Tensor:
    """``D^-½ (A + I) D^-½`` of the kinematic tree given by ``parents`` (−1 for the root), ``(S, S)`` float32."""
    s = len(parents)
    a = torch.eye(s)
    for child, parent in enumerate(parents):
        if parent >= 0:
            a[child, parent] = a[parent, child] = 1.0
    d = a.sum(1).rsqrt()
    return d[:, None] * a * d[None, :]


class GraphConv(nn.Module):
    """Graph convolution ``Â X W`` over the segment axis of ``(B, T, S, F)`` (Kipf & Welling), then :class:`NormAct`."""

    def __init__(self, adjacency: Tensor, n_in: int, n_out: int, dropout: float):
        super().__init__()
        self.register_buffer("adjacency", adjacency.clone())
        self.linear = nn.Linear(n_in, n_out)
        self.post = NormAct(n_out, dropout)

    def forward(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        mixed = torch.einsum("ij,btjf->btif", self.adjacency.to(x.dtype), x)
        return self.post(self.linear(mixed), valid)


def output_head(n_in: int, n_segments: int, output: str) -> nn.Linear:
    """The output layer: ``OUTPUT_WIDTH[output]`` numbers per segment, initialised to predict identity.

    Small random weights and a bias equal to the identity rotation's representation, so an untrained network
    starts at the calibration pose (T-pose, identity) instead of a random orientation.
    """
    width = OUTPUT_WIDTH[output]
    head = nn.Linear(n_in, n_segments * width)
    nn.init.normal_(head.weight, std=1e-3)
    bias = {"quat": [1.0, 0, 0, 0], "6d": [1.0, 0, 0, 0, 1.0, 0], "euler": [0.0, 0, 0]}[output]
    with torch.no_grad():
        head.bias.copy_(torch.tensor(bias).repeat(n_segments))
    return head


def decode(raw: Tensor, output: str) -> Tensor:
    """Unit quaternions ``(..., 4)`` from the head's ``(..., width)`` numbers in representation ``output``."""
    if output == "quat":
        return rt.normalize(raw)
    if output == "6d":
        return rt.from_6d(raw)
    if output == "euler":
        return rt.from_euler_xyz(raw)
    raise ValueError(f"unknown output representation {output!r}; expected one of {tuple(OUTPUT_WIDTH)}")


def initial_orientation(acc: Tensor, mag: Tensor) -> Tensor:
    """TRIAD start ``(B, S, 4)`` from the first sample ``(B, S, 3)``; tilt only where the field is zero."""
    return rt.from_acc_mag(acc, mag)
