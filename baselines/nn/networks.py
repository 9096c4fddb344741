"""The networks of the Deep Inertial Pose study, as torch modules with the training pipeline's contract.

``forward(inputs, state=None) -> (quat (B, T, S, 4), state)``: ``inputs`` holds ``acc``, ``gyr``, ``mag``
``(B, T, S, 3)`` (g, rad/s, normalised field; segment frames), ``dt`` ``(B, T)`` s and ``valid`` ``(B, T)``;
quaternions are ``(w, x, y, z)``, segment→NWU world. Every hidden layer is followed by batch norm, ReLU and
dropout (:mod:`imubench.training.layers`).

- :class:`ModelFreeNet`: all segments' readings in, all segments' orientations out (LSTM or GRU).
- :class:`TGCNNet`: two graph convolutions over the skeleton per time step, then a GRU per segment with weights
  shared across segments (T-GCN, Zhao et al. 2019: spatial graph convolution followed by a gated recurrent unit).
- :class:`ComplementaryNet`: the gyroscope integrated from the previous output, blended with a backbone's
  global orientation by a learned per-segment importance factor (the paper's Hybrid-Complementary-NN). The
  backbone's output is a correction of the sample's own TRIAD (accelerometer + magnetometer) orientation, so an
  untrained network makes the model a classical complementary filter and training only has to learn what the
  TRIAD gets wrong (magnetic disturbances, accelerations); predicting the world orientation from scratch instead
  starts ~88° off on the simulated MTw data and does not recover within the recipe's ~75 optimizer steps.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from baselines.nn.recurrence import complementary_blend
from imubench import rotations_torch as rt
from imubench.training import kernels
from imubench.training.layers import (
    OUTPUT_WIDTH,
    Dense,
    FlatRecurrentStep,
    GraphConv,
    GraphRecurrentStep,
    Recurrent,
    decode,
    evaluating,
    initial_orientation,
    normalized_adjacency,
    numpy_cached,
    numpy_head,
    output_head,
)  # fmt: skip

CHANNELS = 9  # acc, gyr, mag


def sensor_features(inputs: dict[str, Tensor]) -> Tensor:
    """``(B, T, S, 9)``: accelerometer, gyroscope and magnetometer side by side."""
    return torch.cat([inputs["acc"], inputs["gyr"], inputs["mag"]], dim=-1)


class ModelFreeNet(nn.Module):
    """Dense input layer, ``layers`` recurrent layers of ``hidden`` units, linear output per segment.

    ``extra`` adds that many raw output channels per segment after the orientation's (zero at the start), for a
    model that builds on this one (the complementary network's gate); :meth:`raw` returns them.
    """

    def __init__(self, n_segments: int, cell: str, hidden: int, layers: int, dropout: float, output: str,
                 extra: int = 0):  # fmt: skip
        super().__init__()
        self.n_segments, self.output, self.extra = n_segments, output, extra
        self.input = Dense(n_segments * CHANNELS, hidden, dropout)
        self.rnn = Recurrent(cell, hidden, hidden, layers, dropout)
        self.head = output_head(hidden, n_segments, output, extra)

    def raw(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        """The head's numbers ``(B, T, S, width + extra)`` and the recurrent state."""
        x = sensor_features(inputs)
        b, t, s, _ = x.shape
        valid = inputs["valid"]
        h, state = self.rnn(self.input(x.reshape(b, t, s * CHANNELS), valid), valid, state)
        return self.head(h).reshape(b, t, s, OUTPUT_WIDTH[self.output] + self.extra), state

    def forward(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        raw, state = self.raw(inputs, state)
        return decode(raw[..., : OUTPUT_WIDTH[self.output]], self.output), state

    def numpy_stepper(self) -> QuatStepper | None:
        """The eval-mode streaming step in numpy (quaternion output only; None otherwise)."""
        if self.output != "quat" or not evaluating(self):
            return None
        blocks = numpy_cached(self, lambda: (self.input.numpy(), self.rnn.numpy(), numpy_head(self.head)))
        if any(b is None for b in blocks):
            return None
        return QuatStepper(FlatRecurrentStep(*blocks, n_segments=self.n_segments), self.extra)


class TGCNNet(nn.Module):
    """Graph convolutions over the kinematic tree ``parents``, then a per-segment GRU with shared weights."""

    def __init__(self, parents: tuple[int, ...], graph_hidden: int, hidden: int, dropout: float, output: str,
                 extra: int = 0):  # fmt: skip
        super().__init__()
        self.output, self.extra = output, extra
        adjacency = normalized_adjacency(parents)
        self.gc1 = GraphConv(adjacency, CHANNELS, graph_hidden, dropout)
        self.gc2 = GraphConv(adjacency, graph_hidden, graph_hidden, dropout)
        self.rnn = Recurrent("gru", graph_hidden, hidden, 1, dropout)
        self.head = output_head(hidden, 1, output, extra)

    def raw(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        """The head's numbers ``(B, T, S, width + extra)`` and the recurrent state (as :class:`ModelFreeNet`)."""
        valid = inputs["valid"]
        g = self.gc2(self.gc1(sensor_features(inputs), valid), valid)  # (B, T, S, G)
        b, t, s, f = g.shape
        nodes = g.permute(0, 2, 1, 3).reshape(b * s, t, f)  # one sequence per (trial, segment)
        h, state = self.rnn(nodes, valid.repeat_interleave(s, dim=0), state)
        return self.head(h.reshape(b, s, t, -1).permute(0, 2, 1, 3)), state

    def forward(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        raw, state = self.raw(inputs, state)
        return decode(raw[..., : OUTPUT_WIDTH[self.output]], self.output), state

    def numpy_stepper(self) -> QuatStepper | None:
        """The eval-mode streaming step in numpy (quaternion output only; None otherwise)."""
        if self.output != "quat" or not evaluating(self):
            return None
        blocks = numpy_cached(self, lambda: (self.gc1.numpy(), self.gc2.numpy(), self.rnn.numpy(),
                                             numpy_head(self.head)))  # fmt: skip
        if any(b is None for b in blocks):
            return None
        return QuatStepper(GraphRecurrentStep(*blocks), self.extra)


class QuatStepper:
    """Numpy streaming step of a model-free network: MARG features in, the head's quaternions normalised out.

    With ``extra`` channels (a complementary network's gate) the output is ``(..., S, 4 + extra)``: the
    normalised quaternion, then those channels as the head gave them.
    """

    def __init__(self, trunk: FlatRecurrentStep | GraphRecurrentStep, extra: int = 0):
        self.trunk, self.extra = trunk, extra

    def step(self, inputs: dict[str, Any]) -> np.ndarray:
        kernels.marg_features(inputs["acc"], inputs["gyr"], inputs["mag"], self.trunk.features)
        return self._finish(self.trunk())

    def sequence(self, inputs: dict[str, Any]) -> np.ndarray:
        """A whole trial (``acc``, ``gyr``, ``mag`` ``(T, S, 3)``) → ``(T, S, 4)``, as stepping sample by sample."""
        return self._finish(self.trunk.sequence(np.concatenate([inputs["acc"], inputs["gyr"], inputs["mag"]], -1)))

    def _finish(self, raw: np.ndarray) -> np.ndarray:
        q = np.empty(raw.shape[:-1] + (4,))
        kernels.normalize_rows(np.ascontiguousarray(raw[..., :4]).reshape(-1, 4), q.reshape(-1, 4))
        return np.concatenate([q, raw[..., 4:]], axis=-1) if self.extra else q


class ComplementaryNet(nn.Module):
    """``q_t = nlerp(q_{t-1} ⊗ exp(ω_t·dt_t/2), TRIAD_t ⊗ q_net_t; α_{t,s})``, from the TRIAD orientation.

    ``α_{t,s} = sigmoid(logit_s + z_{t,s})`` is the importance of the network's global orientation for segment
    ``s`` at sample ``t``: ``logit_s`` is learned per segment, initialised to ``alpha``; with ``gate`` the
    backbone also outputs ``z_{t,s}`` from what it has seen so far, so the network decides per sample how much
    of each path to keep (trust the gyroscope through a magnetic disturbance or a fast movement, pull towards
    the corrected TRIAD when the body is still). ``z`` starts at exactly zero: an untrained network is the
    classical complementary filter. Without ``gate``, ``α`` is one constant per segment (the earlier design).
    """

    def __init__(self, backbone: nn.Module, n_segments: int, alpha: float, gate: bool = False):
        super().__init__()
        self.backbone, self.gate = backbone, gate
        if gate and getattr(backbone, "extra", 0) != 1:
            raise ValueError("a gated complementary network needs a backbone built with extra=1 (its gate channel)")
        self.alpha_logit = nn.Parameter(torch.full((n_segments,), math.log(alpha / (1.0 - alpha))))

    def forward(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        backbone_in = None if state is None else state["backbone"]
        if self.gate:
            raw, backbone_state = self.backbone.raw(inputs, backbone_in)
            q_net = decode(raw[..., :-1], self.backbone.output)
            alpha = torch.sigmoid(self.alpha_logit.to(raw.dtype)[:, None] + raw[..., -1:])  # (B, T, S, 1)
        else:
            q_net, backbone_state = self.backbone(inputs, backbone_in)
            alpha = torch.sigmoid(self.alpha_logit).to(q_net.dtype)[:, None]  # (S, 1)
        # q ⊗ Δq as a matrix product with Δq's right-multiplication matrix, built for all steps at once: the
        # sequential loop then costs a handful of tensor operations per step.
        step = right_multiplication_matrix(rt.from_rotvec(inputs["gyr"] * inputs["dt"][..., None, None]))
        q_global = rt.multiply(initial_orientation(inputs["acc"], inputs["mag"]), q_net)
        q0 = initial_orientation(inputs["acc"][:, 0], inputs["mag"][:, 0]) if state is None else state["q"]
        q = complementary_blend(step, q_global, q0, alpha)  # the sequential loop, with a hand-written backward
        return q, {"backbone": backbone_state, "q": q[:, -1]}

    def numpy_stepper(self) -> ComplementaryStepper | None:
        """The eval-mode streaming step in numpy (None when the backbone has none)."""
        make = getattr(self.backbone, "numpy_stepper", None)
        backbone = make() if make is not None and evaluating(self) else None
        if backbone is None:
            return None
        logit = np.ascontiguousarray(self.alpha_logit.detach().double().numpy())
        return ComplementaryStepper(backbone, logit, self.gate)


class ComplementaryStepper:
    """Numpy streaming step of :class:`ComplementaryNet` (one call of ``kernels.complementary`` per sample).

    The first sample's TRIAD start comes from the torch function itself (one call per trial), so the sign of
    the state, which every later output inherits, is the torch module's by construction. ``logit`` ``(S,)`` is
    the per-segment importance logit; with ``gate`` the backbone's last channel is added to it per sample.
    """

    def __init__(self, backbone: Any, logit: np.ndarray, gate: bool = False):
        self.backbone, self.logit, self.gate = backbone, logit, gate
        self.q: np.ndarray | None = None

    def _split(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q_net, α)`` from the backbone's output: ``α`` per sample with the gate, else per segment."""
        if self.gate:
            return np.ascontiguousarray(raw[..., :4]), 1.0 / (1.0 + np.exp(-(self.logit + raw[..., 4])))
        return raw, np.broadcast_to(1.0 / (1.0 + np.exp(-self.logit)), raw.shape[:-1])

    def step(self, inputs: dict[str, Any]) -> np.ndarray:
        q_net, alpha = self._split(self.backbone.step(inputs))
        self._start(inputs["acc"], inputs["mag"])
        out = np.empty_like(q_net)
        kernels.complementary(inputs["acc"], inputs["gyr"], inputs["mag"], inputs["dt"], q_net,
                              np.ascontiguousarray(alpha), self.q, out)  # fmt: skip
        return out

    def sequence(self, inputs: dict[str, Any]) -> np.ndarray:
        """A whole trial (``acc``, ``gyr``, ``mag`` ``(T, S, 3)``, ``dt`` ``(T,)``) → ``(T, S, 4)``, as stepping."""
        q_net, alpha = self._split(self.backbone.sequence(inputs))
        self._start(inputs["acc"][0], inputs["mag"][0])
        out = np.empty_like(q_net)
        kernels.complementary_sequence(inputs["acc"], inputs["gyr"], inputs["mag"], inputs["dt"], q_net,
                                       np.ascontiguousarray(alpha), self.q, out)  # fmt: skip
        return out

    def _start(self, acc: np.ndarray, mag: np.ndarray) -> None:
        """The TRIAD start from the first sample ``(S, 3)`` (once per trial; later calls carry the state on)."""
        if self.q is None:
            q0 = initial_orientation(torch.from_numpy(acc), torch.from_numpy(mag))
            self.q = np.ascontiguousarray(q0.numpy(), dtype=np.float64).copy()


def right_multiplication_matrix(p: Tensor) -> Tensor:
    """``(..., 4, 4)`` matrices ``M(p)`` with ``M(p) @ q = q ⊗ p`` for quaternions ``p`` ``(..., 4)``."""
    w, x, y, z = p.unbind(-1)
    return torch.stack([
        torch.stack([w, -x, -y, -z], -1),
        torch.stack([x, w, z, -y], -1),
        torch.stack([y, -z, w, x], -1),
        torch.stack([z, y, -x, w], -1),
    ], dim=-2)  # fmt: skip
