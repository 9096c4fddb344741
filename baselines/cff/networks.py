"""The filter-hybrid (CFF) networks of the Deep Inertial Pose study: Madgwick's filter plus a learned residual.

``forward(inputs, state=None) -> (quat (B, T, S, 4), state)`` as every network of the training pipeline
(:mod:`imubench.training`): ``inputs`` holds ``acc``, ``gyr``, ``mag`` ``(B, T, S, 3)`` (g, rad/s, normalised;
segment frames), ``dt`` ``(B, T)`` s, ``valid`` ``(B, T)``; the detached networks also take ``q_filter``
``(B, T, S, 4)``, Madgwick's output computed beforehand. Quaternions are ``(w, x, y, z)``, segment→NWU world.

The residual: the network's output layer gives a rotation vector ``r`` (rad) per segment, plus a learned constant
per segment (:class:`SegmentOffset`, detached variants), and the estimate is ``q_filter ⊗ exp(r)``, a correction
in the segment frame (the side on which the constant-correction baseline acts). That layer's weights and bias and
the constants start at exactly zero, so an untrained network outputs ``r = 0`` and the estimate *is* the filter's
output (the gradient still reaches that layer and the constants from the first step). The network
sees each segment's MARG readings and the filter's orientation in the 6D representation (its rotation matrix's
first two columns: continuous, unlike a quaternion's sign).

- :class:`DetachedLSTM`, :class:`DetachedTGCN`: the filter runs on its own; the network only corrects it.
- :class:`FeedbackCFF`: the corrected orientation replaces the filter's state at every step, so the network
  and the (differentiable) filter run together through time; stabilisers: ``max_angle`` bounds the residual,
  ``tbptt`` truncates back-propagation, ``learn_gain`` makes the filter's ``beta`` a parameter.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from baselines.cff import kernels as cff_kernels
from baselines.filters.madgwick_torch import madgwick_step
from imubench import rotations_torch as rt
from imubench.training import kernels
from imubench.training.layers import (
    Dense,
    FlatRecurrentStep,
    GraphConv,
    GraphRecurrentStep,
    NormAct,
    Recurrent,
    evaluating,
    initial_orientation,
    normalized_adjacency,
    numpy_cached,
    numpy_cell,
    numpy_head,
)  # fmt: skip

#: Per-segment input channels: acc, gyr, mag (9) and the filter's orientation as 6D (6).
CHANNELS = 15

#: Feature sets of the detached networks: per-segment channels of each.
FEATURES = {"world": CHANNELS, "parent": CHANNELS + 6}


def cff_features(inputs: dict[str, Tensor], q_filter: Tensor) -> Tensor:
    """``(..., S, 15)``: the MARG readings and the filter's orientation (6D) of each segment."""
    return torch.cat([inputs["acc"], inputs["gyr"], inputs["mag"], rt.to_6d(q_filter)], dim=-1)


def parent_relative(q: Tensor, parents: tuple[int, ...]) -> Tensor:
    """``(..., S, 4)``: each segment's orientation in its parent's frame, ``q_parent* ⊗ q_segment``; the root
    (parent −1) gets the identity (its world orientation is already among the world features)."""
    index = [p if p >= 0 else i for i, p in enumerate(parents)]
    rel = rt.multiply(rt.conjugate(q[..., index, :]), q)
    root = torch.tensor([p < 0 for p in parents], device=q.device)[:, None]
    return torch.where(root, rt.identity(q.shape[:-1], dtype=q.dtype, device=q.device), rel)


def hybrid_features(inputs: dict[str, Tensor], q_filter: Tensor, parents: tuple[int, ...] | None) -> Tensor:
    """``(..., S, 15)`` (world: :func:`cff_features`) or, with ``parents``, ``(..., S, 21)``: the world features
    and the 6D of :func:`parent_relative` of the filter's orientations."""
    x = cff_features(inputs, q_filter)
    if parents is None:
        return x
    return torch.cat([x, rt.to_6d(parent_relative(q_filter, parents))], dim=-1)


#: Samples per block of :func:`running_mean`'s scan (bounds the exponents of its in-block weights).
_BLOCK = 128


def running_mean(p: Tensor, dt: Tensor, tau: float, state: tuple[Tensor, Tensor] | None = None
                 ) -> tuple[Tensor, tuple[Tensor, Tensor]]:  # fmt: skip
    """Causal exponentially weighted mean of proposals ``p`` ``(B, T, S, 3)`` over time, weights ``dt`` ``(B, T)``
    (s) decaying with time constant ``tau`` (s; ``inf``: the cumulative mean of everything seen so far).

    ``m_t = num_t / den_t`` with ``num_t = λ_t num_{t-1} + dt_t p_t``, ``den_t = λ_t den_{t-1} + dt_t``,
    ``λ_t = exp(−dt_t / τ)``, from ``num = den = 0`` (or ``state``, carried on); the mean at ``t`` depends only on
    samples up to ``t``. Computed in blocks of :data:`_BLOCK` samples, each a cumulative sum. Returns ``(m, state)``.
    """
    b, t, s, _ = p.shape
    if state is None:
        num, den = p.new_zeros(b, s, 3), p.new_zeros(b, 1, 1)
    else:
        num, den = state
    log_lam = -dt / tau  # (B, T), <= 0
    out = []
    for a in range(0, t, _BLOCK):
        lg = torch.cumsum(log_lam[:, a : a + _BLOCK], dim=1)  # (B, K): log decay from the block's start to t
        grow = torch.exp(-lg)[..., None, None]  # (B, K, 1, 1), <= exp(K·dt/τ)
        decay = torch.exp(lg)[..., None, None]
        w = dt[:, a : a + _BLOCK, None, None] * grow  # (B, K, 1, 1)
        nums = decay * (num[:, None] + torch.cumsum(w * p[:, a : a + _BLOCK], dim=1))
        dens = decay * (den[:, None] + torch.cumsum(w, dim=1))
        out.append(nums / dens)
        num, den = nums[:, -1], dens[:, -1]
    return torch.cat(out, dim=1), (num, den)


def residual_head(n_in: int, n_out: int) -> nn.Linear:
    """The output layer (rotation vectors, rad), all zeros: an untrained network leaves the filter unchanged."""
    head = nn.Linear(n_in, n_out)
    nn.init.zeros_(head.weight)
    nn.init.zeros_(head.bias)
    return head


def bound(r: Tensor, max_angle: float | None) -> Tensor:
    """``max_angle · tanh(r / max_angle)`` per component (rad; identity slope at 0), or ``r`` when unbounded."""
    return r if max_angle is None else max_angle * torch.tanh(r / max_angle)


#: Step-size multiplier of the per-segment constant part of the residual (see :class:`SegmentOffset`).
OFFSET_GAIN = 10.0


class SegmentOffset(nn.Module):
    """A constant residual per segment, ``OFFSET_GAIN · b_s`` (rad), ``b`` starting at zero.

    The constant-correction baseline shows that most of what a correction gains on the simulated MTw data is
    one fixed rotation per segment (up to ~9°). The output layer's bias could learn it, but Adam moves each
    parameter by about the learning rate per step (2e-3 rad), ~75 steps for 9°, while the input-dependent part
    starts to fit the training subjects within an epoch; the gain makes the constant part ten times faster.
    """

    def __init__(self, n_segments: int):
        super().__init__()
        self.b = nn.Parameter(torch.zeros(n_segments, 3))

    def forward(self) -> Tensor:
        return OFFSET_GAIN * self.b


def correct(q_filter: Tensor, r: Tensor) -> Tensor:
    """``q_filter ⊗ exp(r)``: the residual rotation ``r`` ``(..., 3)`` (rad) applied in the segment frame."""
    return rt.multiply(q_filter, rt.from_rotvec(r))


class _SlowOffset:
    """Shared by the detached networks: optional parent-relative features and the slow per-trial offset path.

    ``parents`` (the segment set's kinematic tree) adds the parent-relative features (:func:`hybrid_features`);
    ``offset_tau`` (s, None: no slow path) makes the head emit a per-sample offset proposal beside the fast
    residual, averaged causally over the trial (:func:`running_mean`), and the estimate
    ``q_filter ⊗ exp(c + m_t) ⊗ exp(r_t)`` (``c`` the learned constant, ``m_t`` the running mean, ``r_t`` the
    fast residual); without it the estimate is ``q_filter ⊗ exp(r_t + c)``, as before.
    """

    parents: tuple[int, ...] | None
    offset_tau: float | None
    offset: SegmentOffset

    def _configure(self, parents: tuple[int, ...] | None, features: str, offset_tau: float | None) -> int:
        """Store the options; the per-segment channel count of ``features``."""
        if features not in FEATURES:
            raise ValueError(f"features must be one of {tuple(FEATURES)}, got {features!r}")
        if features == "parent" and parents is None:
            raise ValueError("features='parent' needs the segment set's parents")
        if offset_tau is not None and not offset_tau > 0:
            raise ValueError(f"offset_tau must be > 0 seconds (inf: the cumulative mean), got {offset_tau!r}")
        self.parents = tuple(int(p) for p in parents) if features == "parent" and parents is not None else None
        self.offset_tau = None if offset_tau is None else float(offset_tau)
        return FEATURES[features]

    @property
    def width(self) -> int:
        """Head outputs per segment: the fast residual (3) and, with the slow path, the offset proposal (3)."""
        return 3 if self.offset_tau is None else 6

    def _estimate(self, q_f: Tensor, y: Tensor, dt: Tensor, slow_state: Any) -> tuple[Tensor, Any]:
        """The corrected orientation from the head's output ``y`` ``(B, T, S, width)``."""
        if self.offset_tau is None:
            return correct(q_f, y + self.offset()), None
        m, slow_state = running_mean(y[..., 3:], dt, self.offset_tau, slow_state)
        return correct(correct(q_f, m + self.offset()), y[..., :3]), slow_state

    def _pack(self, rnn_state: Any, slow_state: Any) -> Any:
        return rnn_state if self.offset_tau is None else {"rnn": rnn_state, "slow": slow_state}

    def _unpack(self, state: Any) -> tuple[Any, Any]:
        if state is None:
            return None, None
        return (state, None) if self.offset_tau is None else (state["rnn"], state["slow"])

    def _stepper(self, trunk: FlatRecurrentStep | GraphRecurrentStep) -> DetachedStepper:
        return DetachedStepper(trunk, _offset(self.offset), self.parents, self.offset_tau)


class DetachedLSTM(_SlowOffset, nn.Module):
    """LSTM-MG-detach: all segments' readings and filter orientations in, one residual per segment out.

    ``parents``, ``features`` (``"world"`` or ``"parent"``) and ``offset_tau`` (s) as in :class:`_SlowOffset`;
    the defaults are the original network (same parameters, same output).
    """

    def __init__(self, n_segments: int, hidden: int, layers: int, dropout: float,
                 parents: tuple[int, ...] | None = None, features: str = "world",
                 offset_tau: float | None = None):  # fmt: skip
        super().__init__()
        self.n_segments = n_segments
        self.channels = self._configure(parents, features, offset_tau)
        self.input = Dense(n_segments * self.channels, hidden, dropout)
        self.rnn = Recurrent("lstm", hidden, hidden, layers, dropout)
        self.head = residual_head(hidden, n_segments * self.width)
        self.offset = SegmentOffset(n_segments)

    def forward(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        q_f = inputs["q_filter"]
        x = hybrid_features(inputs, q_f, self.parents)
        b, t, s, c = x.shape
        valid = inputs["valid"]
        rnn_state, slow_state = self._unpack(state)
        h, rnn_state = self.rnn(self.input(x.reshape(b, t, s * c), valid), valid, rnn_state)
        q, slow_state = self._estimate(q_f, self.head(h).reshape(b, t, s, self.width), inputs["dt"], slow_state)
        return q, self._pack(rnn_state, slow_state)

    def numpy_stepper(self) -> DetachedStepper | None:
        """The eval-mode streaming step in numpy (needs ``q_filter`` among the step's inputs)."""
        if not evaluating(self):
            return None
        blocks = numpy_cached(self, lambda: (self.input.numpy(), self.rnn.numpy(), numpy_head(self.head)))
        if any(b is None for b in blocks):
            return None
        dense, rnn, head = blocks
        return self._stepper(FlatRecurrentStep(dense, rnn, head, n_segments=self.n_segments))


class DetachedTGCN(_SlowOffset, nn.Module):
    """TGCN-MG-detach: two graph convolutions over the skeleton, a per-segment GRU (shared weights), a residual.

    ``features`` and ``offset_tau`` as in :class:`_SlowOffset` (the defaults: the original network).
    """

    def __init__(self, parents: tuple[int, ...], graph_hidden: int, hidden: int, dropout: float,
                 features: str = "world", offset_tau: float | None = None):  # fmt: skip
        super().__init__()
        channels = self._configure(parents, features, offset_tau)
        adjacency = normalized_adjacency(parents)
        self.gc1 = GraphConv(adjacency, channels, graph_hidden, dropout)
        self.gc2 = GraphConv(adjacency, graph_hidden, graph_hidden, dropout)
        self.rnn = Recurrent("gru", graph_hidden, hidden, 1, dropout)
        self.head = residual_head(hidden, self.width)
        self.offset = SegmentOffset(len(parents))

    def forward(self, inputs: dict[str, Tensor], state: Any = None) -> tuple[Tensor, Any]:
        q_f = inputs["q_filter"]
        valid = inputs["valid"]
        rnn_state, slow_state = self._unpack(state)
        g = self.gc2(self.gc1(hybrid_features(inputs, q_f, self.parents), valid), valid)  # (B, T, S, G)
        b, t, s, f = g.shape
        nodes = g.permute(0, 2, 1, 3).reshape(b * s, t, f)  # one sequence per (trial, segment)
        h, rnn_state = self.rnn(nodes, valid.repeat_interleave(s, dim=0), rnn_state)
        y = self.head(h).reshape(b, s, t, self.width).permute(0, 2, 1, 3)
        q, slow_state = self._estimate(q_f, y, inputs["dt"], slow_state)
        return q, self._pack(rnn_state, slow_state)

    def numpy_stepper(self) -> DetachedStepper | None:
        """The eval-mode streaming step in numpy (needs ``q_filter`` among the step's inputs)."""
        if not evaluating(self):
            return None
        blocks = numpy_cached(self, lambda: (self.gc1.numpy(), self.gc2.numpy(), self.rnn.numpy(),
                                             numpy_head(self.head)))  # fmt: skip
        if any(b is None for b in blocks):
            return None
        return self._stepper(GraphRecurrentStep(*blocks))


def _offset(offset: SegmentOffset) -> np.ndarray:
    """The constant residual ``(S, 3)`` rad as float64 numpy (computed by the module itself)."""
    with torch.no_grad():
        return np.ascontiguousarray(offset().double().numpy(), dtype=np.float64).copy()


class DetachedStepper:
    """Numpy streaming step of the detached networks: MARG + the filter's 6D (+ the parent-relative 6D) in,
    ``q_filter ⊗ exp(r + offset)`` out, or with the slow path ``q_filter ⊗ exp(offset + m) ⊗ exp(r)`` (the
    running mean ``m`` of the proposals is part of the stepper's state)."""

    def __init__(self, trunk: FlatRecurrentStep | GraphRecurrentStep, offset: np.ndarray,
                 parents: tuple[int, ...] | None = None, offset_tau: float | None = None):  # fmt: skip
        self.trunk, self.offset = trunk, offset
        self.parents = None if parents is None else np.asarray(parents, dtype=np.int64)
        self.tau = offset_tau
        self.channels = FEATURES["world" if parents is None else "parent"]
        s = offset.shape[0]
        self._r = kernels.empty(*offset.shape)
        self._num, self._den = kernels.empty(s, 3), kernels.empty(1)
        self._slow, self._tmp = kernels.empty(s, 3), kernels.empty(s, 4)

    def step(self, inputs: dict[str, Any]) -> np.ndarray:
        q_f = inputs["q_filter"]
        features = self.trunk.features
        kernels.cff_features(inputs["acc"], inputs["gyr"], inputs["mag"], q_f, features)
        if self.parents is not None:
            cff_kernels.parent_features(q_f, self.parents, features, CHANNELS)
        y = self.trunk()
        q = np.empty_like(q_f)
        if self.tau is None:
            np.add(y, self.offset, out=self._r)
            kernels.correct(q_f, self._r, q)
            return q
        cff_kernels.slow_offset(y, self.offset, float(inputs["dt"]), self.tau, self._num, self._den, self._slow)
        kernels.correct(q_f, self._slow, self._tmp)
        kernels.correct(self._tmp, np.ascontiguousarray(y[:, :3]), q)
        return q

    def sequence(self, inputs: dict[str, Any]) -> np.ndarray:
        """A whole trial (``acc``, ``gyr``, ``mag`` ``(T, S, 3)``, ``q_filter`` ``(T, S, 4)``) → ``(T, S, 4)``, as
        stepping (the feature, offset and correction kernels are row-wise: rows are (sample, segment) pairs)."""
        q_f = inputs["q_filter"]
        t, s, _ = q_f.shape
        rows = t * s
        c = self.channels
        features = kernels.empty(rows, c)
        kernels.cff_features(*(inputs[k].reshape(rows, 3) for k in ("acc", "gyr", "mag")), q_f.reshape(rows, 4),
                             features)  # fmt: skip
        if self.parents is not None:
            cff_kernels.parent_features_sequence(q_f, self.parents, features.reshape(t, s, c), CHANNELS)
        y = self.trunk.sequence(features.reshape(t, s, c))
        q = np.empty((t, s, 4))
        if self.tau is None:
            r = np.add(y, self.offset)
            kernels.correct(q_f.reshape(rows, 4), np.ascontiguousarray(r).reshape(rows, 3), q.reshape(rows, 4))
            return q
        y = np.ascontiguousarray(y)
        slow = kernels.empty(t, s, 3)
        cff_kernels.slow_offset_sequence(y, self.offset, np.ascontiguousarray(inputs["dt"], dtype=np.float64),
                                         self.tau, self._num, self._den, slow)  # fmt: skip
        tmp = kernels.empty(rows, 4)
        kernels.correct(q_f.reshape(rows, 4), slow.reshape(rows, 3), tmp)
        kernels.correct(tmp, np.ascontiguousarray(y[..., :3]).reshape(rows, 3), q.reshape(rows, 4))
        return q


class FeedbackCFF(nn.Module):
    """LSTM/TGCN-MG-feedback: the state ``x_t = f(x_{t-1}, MARG_t) ⊗ exp(r_t)`` with ``f`` the torch Madgwick step.

    ``kind="lstm"``: a dense layer over all segments and an LSTM cell; ``kind="tgcn"``: two graph convolutions
    and a GRU cell per segment (shared weights). ``beta`` (rad/s) is the filter gain, a parameter (through its
    logarithm, so it stays positive) when ``learn_gain``. ``max_angle`` (rad) bounds each component of the fed-back
    residual ``r_t``; ``tbptt`` cuts the gradient through the state every that many steps (None: the whole
    sequence). Without ``output_path`` the estimate is the state itself (the paper's feedback network); with it
    the network also emits an output correction that is not fed back, ``q_t = x_t ⊗ exp(c + o_t)`` (``c`` a
    learned constant per segment, :class:`SegmentOffset`): a constant mounting offset, which fed back would be
    integrated into a drift, has a path of its own, and the loop keeps only what changes the filter's dynamics.
    Every output starts at zero: the untrained network is the filter.
    """

    def __init__(self, kind: str, n_segments: int, parents: tuple[int, ...], hidden: int, graph_hidden: int,
                 dropout: float, beta: float, learn_gain: bool, max_angle: float | None, tbptt: int | None,
                 use_mag: bool = True, output_path: bool = False):  # fmt: skip
        super().__init__()
        if kind not in ("lstm", "tgcn"):
            raise ValueError(f"kind must be 'lstm' or 'tgcn', got {kind!r}")
        self.kind, self.n_segments = kind, n_segments
        self.max_angle, self.tbptt, self.use_mag = max_angle, tbptt, use_mag
        self.output_path = bool(output_path)
        self.width = 6 if self.output_path else 3  # per segment: fed-back residual (+ output correction)
        log_beta = torch.tensor(math.log(beta))
        if learn_gain:
            self.log_beta = nn.Parameter(log_beta)
        else:
            self.register_buffer("log_beta", log_beta)
        if kind == "lstm":
            self.input = Dense(n_segments * CHANNELS, hidden, dropout)
            self.cell: nn.Module = nn.LSTMCell(hidden, hidden)
            self.post = NormAct(hidden, dropout)
            self.head = residual_head(hidden, n_segments * self.width)
        else:
            adjacency = normalized_adjacency(parents)
            self.gc1 = GraphConv(adjacency, CHANNELS, graph_hidden, dropout)
            self.gc2 = GraphConv(adjacency, graph_hidden, graph_hidden, dropout)
            self.cell = nn.GRUCell(graph_hidden, hidden)
            self.post = NormAct(hidden, dropout)
            self.head = residual_head(hidden, self.width)
        if self.output_path:
            self.offset = SegmentOffset(n_segments)

    @property
    def beta(self) -> Tensor:
        return self.log_beta.exp()

    def _residual(self, x: Tensor, valid: Tensor, h: Any) -> tuple[Tensor, Any]:
        """One step of the network: features ``(B, S, 15)`` -> outputs ``(B, S, width)`` and the new cell state."""
        b, s, _ = x.shape
        if self.kind == "lstm":
            z = self.input(x.reshape(b, 1, s * CHANNELS), valid[:, None])[:, 0]
            h = self.cell(z, h)
            y = self.post(h[0][:, None], valid[:, None])[:, 0]
            return self.head(y).reshape(b, s, self.width), h
        g = self.gc2(self.gc1(x[:, None], valid[:, None]), valid[:, None])[:, 0]  # (B, S, G)
        h = self.cell(g.reshape(b * s, -1), h)
        y = self.post(h.reshape(b, 1, s, -1), valid[:, None])[:, 0]
        return self.head(y), h

    def forward(self, inputs: dict[str, Tensor], state: Any = None, *,
                record: list[dict[str, Tensor]] | None = None) -> tuple[Tensor, Any]:  # fmt: skip
        """Run the filter and the network together; ``record`` (a list) collects each step's fed-back residual and
        state."""
        acc, gyr, dt, valid = inputs["acc"], inputs["gyr"], inputs["dt"], inputs["valid"]
        mag = inputs["mag"] if self.use_mag else None
        if state is None and "q_start" in inputs:  # a training window: where the plain filter would be
            q, h = inputs["q_start"][:, 0].to(acc.dtype), None
        elif state is None:
            q = initial_orientation(acc[:, 0], inputs["mag"][:, 0] if self.use_mag else torch.zeros_like(acc[:, 0]))
            h = None
        else:
            q, h = state["q"], state["h"]
        beta = self.beta.to(acc.dtype)
        out = []
        for t in range(acc.shape[1]):
            m = None if mag is None else mag[:, t]
            q_f = madgwick_step(q, acc[:, t], gyr[:, t], m, dt[:, t, None], beta)
            x = torch.cat([acc[:, t], gyr[:, t], inputs["mag"][:, t], rt.to_6d(q_f)], dim=-1)
            y, h = self._residual(x, valid[:, t], h)
            r = bound(y[..., :3], self.max_angle)
            q = correct(q_f, r)
            out.append(correct(q, y[..., 3:] + self.offset()) if self.output_path else q)
            if record is not None:
                if q.requires_grad:
                    q.retain_grad()  # the gradient reaching each step's state, for the divergence study
                record.append({"q": q, "r": r})
            if self.tbptt and (t + 1) % self.tbptt == 0:
                # Truncated back-propagation: the next step starts from the same values, without their history.
                q = q.detach()
                h = tuple(v.detach() for v in h) if isinstance(h, tuple) else h.detach()
        return torch.stack(out, dim=1), {"q": q, "h": h}

    def numpy_stepper(self) -> FeedbackStepper | None:
        """The eval-mode loop in numpy (:class:`FeedbackStepper`); None in training mode."""
        if not evaluating(self):
            return None
        blocks = numpy_cached(self, self._numpy_blocks)
        return None if blocks is None else FeedbackStepper(self, blocks)

    def _numpy_blocks(self) -> tuple[Any, ...] | None:
        cell, head = numpy_cell(self.cell, self.post), numpy_head(self.head)
        front = (self.input.numpy(),) if self.kind == "lstm" else (self.gc1.numpy(), self.gc2.numpy())
        if cell is None or any(b is None for b in front):
            return None
        return (*front, cell, head)


class FeedbackStepper:
    """Numpy twin of :class:`FeedbackCFF` in eval mode: the state (the last corrected orientation and the cell's
    state) is carried from call to call; ``step`` is one sample, ``sequence`` a whole trial, the same compiled
    loop (:func:`baselines.cff.kernels.feedback_lstm` / ``feedback_tgcn``) either way, so they agree exactly.
    The first sample starts the filter at the TRIAD orientation of its readings (the module's start)."""

    def __init__(self, module: FeedbackCFF, blocks: tuple[Any, ...]):
        self.kind, self.blocks = module.kind, blocks
        self.beta = float(module.beta.detach().double())
        self.use_mag = bool(module.use_mag)
        self.max_angle = -1.0 if module.max_angle is None else float(module.max_angle)  # <= 0: unbounded
        s = module.n_segments
        # The output path's constant (S, 3); an empty one: the estimate is the state.
        self.offset = _offset(module.offset) if module.output_path else kernels.empty(0, 3)
        self._q: np.ndarray | None = None  # None until the first sample (its TRIAD start)
        self._q_f, self._feat = kernels.empty(s, 4), kernels.empty(s, CHANNELS)
        self._r, self._o = kernels.empty(s, module.width), kernels.empty(s, 3)
        if self.kind == "lstm":
            dense, layer, _ = blocks
            self._z, self._state = kernels.empty(1, dense.n_out), layer.new_state(1)  # h, c, gates, y
        else:
            gc1, gc2, gru, _ = blocks
            self._scratch = (kernels.empty(s, gc1.n_in), kernels.empty(s, gc1.n_out), kernels.empty(s, gc2.n_in),
                             kernels.empty(s, gc2.n_out))  # fmt: skip
            self._state = gru.new_state(s)  # h, gi, gh, y

    def _run(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """``acc, gyr, mag`` ``(T, S, 3)``, ``dt`` ``(T,)`` → ``(T, S, 4)``, carrying the state on."""
        if self._q is None:
            self._q = kernels.empty(acc.shape[1], 4)
            kernels.triad(acc[0], mag[0] if self.use_mag else np.zeros_like(acc[0]), self._q)
        out = np.empty((acc.shape[0], acc.shape[1], 4))
        common = (acc, gyr, mag, dt, self.beta, self.use_mag, self.max_angle, self.offset, self._q)
        if self.kind == "lstm":
            dense, layer, head = self.blocks
            h, c, gates, y = self._state
            # The one-row views are made at each call, not kept: an unpickled stepper's copies of kept views would no
            # longer share memory with the arrays they view (the kernel would read stale features).
            cff_kernels.feedback_lstm(*common, dense.wt, dense.b, layer.wt, layer.b, h, c, gates, layer.scale,
                                      layer.shift, head.wt, head.b, self._q_f, self._feat,
                                      self._feat.reshape(1, -1), self._z, y, self._r, self._r.reshape(1, -1),
                                      self._o, out)  # fmt: skip
        else:
            gc1, gc2, gru, head = self.blocks
            h, gi, gh, y = self._state
            mixed1, g1, mixed2, g2 = self._scratch
            cff_kernels.feedback_tgcn(*common, gc1.a, gc1.linear.wt, gc1.linear.b, gc2.linear.wt, gc2.linear.b,
                                      gru.w_ih_t, gru.b_ih, gru.w_hh_t, gru.b_hh, h, gi, gh, gru.scale, gru.shift,
                                      head.wt, head.b, self._q_f, self._feat, mixed1, g1, mixed2, g2, y, self._r,
                                      self._o, out)  # fmt: skip
        return out

    def step(self, inputs: dict[str, Any]) -> np.ndarray:
        """One sample: ``acc``, ``gyr``, ``mag`` ``(S, 3)``, ``dt`` s → ``(S, 4)``."""
        one = [np.ascontiguousarray(inputs[k], dtype=np.float64)[None] for k in ("acc", "gyr", "mag")]
        return self._run(*one, np.array([float(inputs["dt"])]))[0]

    def sequence(self, inputs: dict[str, Any]) -> np.ndarray:
        """A whole trial: ``acc``, ``gyr``, ``mag`` ``(T, S, 3)``, ``dt`` ``(T,)`` s → ``(T, S, 4)``."""
        arrays = [np.ascontiguousarray(inputs[k], dtype=np.float64) for k in ("acc", "gyr", "mag", "dt")]
        return self._run(*arrays)
