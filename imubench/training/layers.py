"""Building blocks for learned estimators, in the paper's layer pattern.

Every hidden layer is followed by batch norm, ReLU and dropout (the recipe: "all layers, except for the
outputs, were followed by BN and a ReLU", dropout 20 %). Batch norm over padded sequences uses only the real
(unpadded) samples, so the padding length of a batch never changes the statistics. Tensors are ``(B, T, F)``
or ``(B, T, S, F)`` with a ``(B, T)`` validity mask; quaternions are ``(w, x, y, z)``, segment→NWU world.

Each block also has an inference-only float64 numpy counterpart for the streaming step (``Dense.numpy()``,
``GraphConv.numpy()``, ``Recurrent.numpy()``, :func:`numpy_head`): weights extracted once as contiguous
arrays, batch norm in eval mode folded into the preceding linear map (or applied as an affine map after a
recurrent layer), dropout the identity, each layer one compiled call (:mod:`imubench.training.kernels`), and
each also a ``sequence`` form for a whole trial ``(T, ...)`` with the same arithmetic per sample. A network built
from them offers ``numpy_stepper()`` (see :class:`imubench.training.TorchEstimator`).
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import chain
from typing import Any, TypeVar

import numpy as np
import torch
from torch import Tensor, nn

from imubench import rotations_torch as rt
from imubench.training import kernels

_T = TypeVar("_T")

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

    def affine(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Eval-mode batch norm as ``x · scale + shift`` (float64 ``(F,)`` each); None in training mode or
        without running statistics (then batch norm depends on the batch)."""
        bn = self.norm.bn
        if self.training or bn.training or bn.running_mean is None or bn.running_var is None:
            return None
        scale = 1.0 / torch.sqrt(bn.running_var.detach().double() + bn.eps)
        if bn.weight is not None:
            scale = scale * bn.weight.detach().double()
        shift = -bn.running_mean.detach().double() * scale
        if bn.bias is not None:
            shift = shift + bn.bias.detach().double()
        return _array(scale), _array(shift)


class Dense(nn.Module):
    """A hidden linear layer followed by :class:`NormAct`."""

    def __init__(self, n_in: int, n_out: int, dropout: float):
        super().__init__()
        self.linear = nn.Linear(n_in, n_out)
        self.post = NormAct(n_out, dropout)

    def forward(self, x: Tensor, valid: Tensor | None = None) -> Tensor:
        return self.post(self.linear(x), valid)

    def numpy(self) -> NumpyLinear | None:
        """The eval-mode layer as one linear map with ReLU (batch norm folded in); None in training mode."""
        return _folded(self.linear, self.post)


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

    def numpy(self) -> NumpyRecurrent | None:
        """The eval-mode layers (cell, then batch norm's affine map and ReLU); None in training mode."""
        layers: list[_NumpyLSTMLayer | _NumpyGRULayer] = []
        for rnn, post in zip(self.rnns, self.posts, strict=True):
            bn = post.affine()
            if bn is None or rnn.training or rnn.num_layers != 1 or rnn.bidirectional or not rnn.bias or rnn.proj_size:
                return None
            weights = (rnn.weight_ih_l0, rnn.weight_hh_l0, rnn.bias_ih_l0, rnn.bias_hh_l0)
            layers.append(_numpy_layer(isinstance(rnn, nn.LSTM), *weights, bn))
        return NumpyRecurrent(tuple(layers))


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

    def numpy(self) -> NumpyGraphConv | None:
        """The eval-mode layer: ``relu((Â X) W'ᵀ + b')`` with batch norm folded into ``W', b'``; None in training."""
        lin = _folded(self.linear, self.post)
        return None if lin is None else NumpyGraphConv(_array(self.adjacency), lin)


def output_head(n_in: int, n_segments: int, output: str, extra: int = 0) -> nn.Linear:
    """The output layer: ``OUTPUT_WIDTH[output] + extra`` numbers per segment, initialised to predict identity.

    Small random weights and a bias equal to the identity rotation's representation, so an untrained network
    starts at the calibration pose (T-pose, identity) instead of a random orientation. The ``extra`` channels
    (e.g. a complementary network's gate) start at exactly zero, weights and bias, so they change nothing
    until training moves them (their gradient is not zero).
    """
    width = OUTPUT_WIDTH[output]
    head = nn.Linear(n_in, n_segments * (width + extra))
    nn.init.normal_(head.weight, std=1e-3)
    bias = {"quat": [1.0, 0, 0, 0], "6d": [1.0, 0, 0, 0, 1.0, 0], "euler": [0.0, 0, 0]}[output] + [0.0] * extra
    with torch.no_grad():
        head.bias.copy_(torch.tensor(bias).repeat(n_segments))
        if extra:
            head.weight.view(n_segments, width + extra, n_in)[:, width:].zero_()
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


# --- inference-only numpy counterparts (the streaming step) ------------------------------------------------------
def _array(t: Tensor) -> np.ndarray:
    """A float64, C-contiguous numpy copy of ``t`` (never a view of the module's memory)."""
    return np.array(t.detach().to(torch.float64).cpu().numpy(), dtype=np.float64, order="C")


def _transposed(w: np.ndarray) -> np.ndarray:
    """``w.T`` as a C-contiguous float64 array (the kernels run their inner loop over ``w``'s rows)."""
    return np.ascontiguousarray(np.asarray(w, dtype=np.float64).T)


def _folded(linear: nn.Linear, post: NormAct) -> NumpyLinear | None:
    """``relu(bn(x Wᵀ + b))`` in eval mode as ``relu(x W'ᵀ + b')``, ``W' = scale·W``, ``b' = scale·b + shift``."""
    bn = post.affine()
    if bn is None or linear.training:
        return None
    scale, shift = bn
    w = _array(linear.weight) * scale[:, None]
    b = (_array(linear.bias) if linear.bias is not None else np.zeros(len(scale))) * scale + shift
    return NumpyLinear(np.ascontiguousarray(w), np.ascontiguousarray(b), relu=True)


def numpy_head(linear: nn.Linear) -> NumpyLinear:
    """The output layer (no batch norm, no activation) as a :class:`NumpyLinear`."""
    bias = _array(linear.bias) if linear.bias is not None else np.zeros(linear.out_features)
    return NumpyLinear(_array(linear.weight), bias, relu=False)


def numpy_cell(cell: nn.LSTMCell | nn.GRUCell, post: NormAct) -> _NumpyLSTMLayer | _NumpyGRULayer | None:
    """An eval-mode ``nn.LSTMCell`` or ``nn.GRUCell`` and the :class:`NormAct` after it as one numpy layer
    (the kernels of :class:`Recurrent`'s layers; ``new_state(n)``, called on rows ``(N, F)``); None in training
    mode or without a bias."""
    bn = post.affine()
    if bn is None or cell.training or not cell.bias:
        return None
    return _numpy_layer(isinstance(cell, nn.LSTMCell), cell.weight_ih, cell.weight_hh, cell.bias_ih, cell.bias_hh, bn)


def _numpy_layer(lstm: bool, w_ih: Tensor, w_hh: Tensor, b_ih: Tensor, b_hh: Tensor,
                 bn: tuple[np.ndarray, np.ndarray]) -> _NumpyLSTMLayer | _NumpyGRULayer:  # fmt: skip
    if lstm:  # one matrix [W_ih | W_hh] and one bias: one pass over the gates
        return _NumpyLSTMLayer(_array(torch.cat([w_ih, w_hh], dim=1)), _array(b_ih) + _array(b_hh), *bn)
    return _NumpyGRULayer(_array(w_ih), _array(b_ih), _array(w_hh), _array(b_hh), *bn)


def evaluating(module: nn.Module) -> bool:
    """Whether ``module`` and all its submodules are in eval mode (the numpy step exists only there)."""
    return not any(m.training for m in module.modules())


def numpy_cached(module: nn.Module, build: Callable[[], _T]) -> _T:
    """``build()``, the numpy weights of ``module``, extracted once and kept on the module until any of its
    parameters or buffers changes (in place, or replaced) or its mode does."""
    try:
        key: Any = (evaluating(module), tuple((t.data_ptr(), t._version, t.dtype, t.shape)
                                              for t in chain(module.parameters(), module.buffers())))  # fmt: skip
    except RuntimeError:  # inference tensors have no version counter: do not cache
        return build()
    hit = module.__dict__.get("_numpy_cache")
    if hit is not None and hit[0] == key:
        return hit[1]
    value = build()
    module.__dict__["_numpy_cache"] = (key, value)
    return value


class NumpyLinear:
    """``out = x Wᵀ + b`` (ReLU when ``relu``) on rows ``x`` ``(N, I)``; a :class:`Dense` in eval mode or a head.
    ``W`` ``(O, I)`` is kept transposed, ``wt`` ``(I, O)``, the kernels' layout."""

    def __init__(self, w: np.ndarray, b: np.ndarray, relu: bool):
        self.wt, self.b, self.relu = _transposed(w), b, bool(relu)
        self.n_in, self.n_out = w.shape[1], w.shape[0]

    def __call__(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        kernels.linear(self.wt, self.b, x, out, self.relu)
        return out


class NumpyGraphConv:
    """:class:`GraphConv` in eval mode: ``out = relu((Â x) W'ᵀ + b')`` on ``x`` ``(S, I)``, ``mixed`` scratch."""

    def __init__(self, adjacency: np.ndarray, linear: NumpyLinear):
        self.a, self.linear = adjacency, linear
        self.n_in, self.n_out = linear.n_in, linear.n_out

    def __call__(self, x: np.ndarray, mixed: np.ndarray, out: np.ndarray) -> np.ndarray:
        kernels.graph_conv(self.a, self.linear.wt, self.linear.b, x, mixed, out)
        return out

    def sequence(self, x: np.ndarray, mixed: np.ndarray) -> np.ndarray:
        """The layer at every time step of ``x`` ``(T, S, I)``: ``(T, S, O)``, the same arithmetic as one step."""
        out = kernels.empty(x.shape[0], x.shape[1], self.n_out)
        kernels.graph_conv_sequence(self.a, self.linear.wt, self.linear.b, x, mixed, out)
        return out


class _NumpyLSTMLayer:
    """One LSTM layer and its batch norm + ReLU; state per row: ``h``, ``c`` (PyTorch gate order i, f, g, o)."""

    def __init__(self, w: np.ndarray, b: np.ndarray, scale: np.ndarray, shift: np.ndarray):
        self.wt, self.b, self.scale, self.shift = _transposed(w), b, scale, shift
        self.hidden = len(scale)

    def new_state(self, n: int) -> tuple[np.ndarray, ...]:
        h = self.hidden
        return kernels.empty(n, h), kernels.empty(n, h), kernels.lstm_scratch(h), kernels.empty(n, h)  # h, c, gates, y

    def __call__(self, x: np.ndarray, st: tuple[np.ndarray, ...]) -> np.ndarray:
        h, c, gates, y = st
        kernels.lstm_layer(self.wt, self.b, x, h, c, gates, self.scale, self.shift, y)
        return y

    def sequence(self, x: np.ndarray, st: tuple[np.ndarray, ...]) -> np.ndarray:
        """The layer over ``x`` ``(T, N, I)`` from state ``st`` (carried on): ``(T, N, H)``."""
        h, c, gates, _ = st
        y = kernels.empty(x.shape[0], x.shape[1], self.hidden)
        kernels.lstm_sequence(self.wt, self.b, x, h, c, gates, self.scale, self.shift, y)
        return y


class _NumpyGRULayer:
    """One GRU layer and its batch norm + ReLU; state per row: ``h`` (PyTorch gate order r, z, n)."""

    def __init__(self, w_ih: np.ndarray, b_ih: np.ndarray, w_hh: np.ndarray, b_hh: np.ndarray, scale: np.ndarray,
                 shift: np.ndarray):  # fmt: skip
        self.w_ih_t, self.b_ih, self.w_hh_t, self.b_hh = _transposed(w_ih), b_ih, _transposed(w_hh), b_hh
        self.scale, self.shift = scale, shift
        self.hidden = len(scale)

    def new_state(self, n: int) -> tuple[np.ndarray, ...]:
        h = self.hidden
        return kernels.empty(n, h), kernels.gru_scratch(h), kernels.empty(3 * h), kernels.empty(n, h)  # h, gi, gh, y

    def __call__(self, x: np.ndarray, st: tuple[np.ndarray, ...]) -> np.ndarray:
        h, gi, gh, y = st
        kernels.gru_layer(self.w_ih_t, self.b_ih, self.w_hh_t, self.b_hh, x, h, gi, gh, self.scale, self.shift, y)
        return y

    def sequence(self, x: np.ndarray, st: tuple[np.ndarray, ...]) -> np.ndarray:
        """The layer over ``x`` ``(T, N, I)`` from state ``st`` (carried on): ``(T, N, H)``."""
        h, gi, gh, _ = st
        y = kernels.empty(x.shape[0], x.shape[1], self.hidden)
        kernels.gru_sequence(self.w_ih_t, self.b_ih, self.w_hh_t, self.b_hh, x, h, gi, gh, self.scale, self.shift, y)
        return y


class NumpyRecurrent:
    """:class:`Recurrent` in eval mode: ``y = self(x, state)`` for rows ``x`` ``(N, F)``, ``state`` from
    :meth:`new_state` (zeros: the torch modules' initial state), updated in place."""

    def __init__(self, layers: tuple[_NumpyLSTMLayer | _NumpyGRULayer, ...]):
        self.layers = layers
        self.hidden = layers[-1].hidden

    def new_state(self, n: int) -> list[tuple[np.ndarray, ...]]:
        return [layer.new_state(n) for layer in self.layers]

    def __call__(self, x: np.ndarray, state: list[tuple[np.ndarray, ...]]) -> np.ndarray:
        for layer, st in zip(self.layers, state, strict=True):
            x = layer(x, st)
        return x

    def sequence(self, x: np.ndarray, state: list[tuple[np.ndarray, ...]]) -> np.ndarray:
        """Every layer over a whole sequence ``x`` ``(T, N, F)`` in turn, ``state`` carried on: ``(T, N, H)``."""
        for layer, st in zip(self.layers, state, strict=True):
            x = layer.sequence(x, st)
        return x


class FlatRecurrentStep:
    """One streaming sample of ``Dense → Recurrent → head`` over all segments' features side by side.

    The caller writes the features into :attr:`features` ``(S, C)``; calling returns the head's output as
    ``(S, width)`` (a buffer reused by the next call). A fresh object has a fresh (zero) recurrent state.
    """

    def __init__(self, dense: NumpyLinear, rnn: NumpyRecurrent, head: NumpyLinear, n_segments: int):
        self.dense, self.rnn, self.head = dense, rnn, head
        self.features = kernels.empty(n_segments, dense.n_in // n_segments)
        self._z = kernels.empty(1, dense.n_out)
        self._state = rnn.new_state(1)
        self._out = kernels.empty(n_segments, head.n_out // n_segments)

    def __call__(self) -> np.ndarray:
        # Flat views made per call (not kept: a pickled or copied stepper would lose the aliasing).
        self.dense(self.features.reshape(1, -1), self._z)
        self.head(self.rnn(self._z, self._state), self._out.reshape(1, -1))
        return self._out

    def sequence(self, features: np.ndarray) -> np.ndarray:
        """Whole trial: ``features`` ``(T, S, C)`` → ``(T, S, width)``, carrying the recurrent state on; each
        sample's arithmetic is that of a call (the dense layer and the head are row-wise, rows = samples)."""
        t, s, _ = features.shape
        z = self.dense(features.reshape(t, -1), kernels.empty(t, self.dense.n_out))
        y = self.rnn.sequence(z.reshape(t, 1, -1), self._state)
        return self.head(y.reshape(t, -1), kernels.empty(t, self.head.n_out)).reshape(t, s, -1)


class GraphRecurrentStep:
    """One streaming sample of two graph convolutions, a per-segment recurrent layer (shared weights) and a
    per-segment head; :attr:`features` ``(S, C)`` in, ``(S, width)`` out (as :class:`FlatRecurrentStep`)."""

    def __init__(self, gc1: NumpyGraphConv, gc2: NumpyGraphConv, rnn: NumpyRecurrent, head: NumpyLinear):
        s = gc1.a.shape[0]
        self.gc1, self.gc2, self.rnn, self.head = gc1, gc2, rnn, head
        self.features = kernels.empty(s, gc1.n_in)
        self._mixed1, self._g1 = kernels.empty(s, gc1.n_in), kernels.empty(s, gc1.n_out)
        self._mixed2, self._g2 = kernels.empty(s, gc2.n_in), kernels.empty(s, gc2.n_out)
        self._state = rnn.new_state(s)
        self._out = kernels.empty(s, head.n_out)

    def __call__(self) -> np.ndarray:
        self.gc2(self.gc1(self.features, self._mixed1, self._g1), self._mixed2, self._g2)
        self.head(self.rnn(self._g2, self._state), self._out)
        return self._out

    def sequence(self, features: np.ndarray) -> np.ndarray:
        """Whole trial: ``features`` ``(T, S, C)`` → ``(T, S, width)``, carrying the recurrent state on (as
        :meth:`FlatRecurrentStep.sequence`; the head's rows are (sample, segment) pairs)."""
        t, s, _ = features.shape
        g = self.gc2.sequence(self.gc1.sequence(features, self._mixed1), self._mixed2)
        y = self.rnn.sequence(g, self._state)
        return self.head(y.reshape(t * s, -1), kernels.empty(t * s, self.head.n_out)).reshape(t, s, -1)
