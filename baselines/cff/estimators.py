"""Estimator classes of the filter-hybrid (CFF) networks: hyperparameters as constructor keywords.

The filter is Madgwick's MARG filter (``filter_beta`` rad/s, the suite's default 0.041), started by TRIAD on the
first sample exactly as ``madgwick-marg``. The detached variants run the numba filter in :meth:`prepare` (a whole
trial, also what the training pipeline feeds them) and in :meth:`prepare_step` (streaming, one sample), so
``step`` equals ``estimate``. The feedback variants run the torch twin inside the network. Hidden sizes are
small on purpose: the recipe has to train on 2 shared CPU cores (docs/learned.md has the timings).

``lstm-mi-detach`` and ``tgcn-mi-detach`` are the detached design on Madgwick's IMU-only filter (``filter_beta``
0.033, as ``madgwick-imu``), with parent-relative features and a slow per-trial offset path (docs/cff.md).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from torch import nn

from baselines.cff.networks import FEATURES, DetachedLSTM, DetachedTGCN, FeedbackCFF
from baselines.filters.base import initial_orientation
from baselines.filters.madgwick import MadgwickIMU, MadgwickMARG, madgwick
from imubench.errors import ParameterError
from imubench.estimators import TrialSpec
from imubench.training import TorchEstimator, TrainConfig, positive_sizes, segment_set

WEIGHTS = Path(__file__).resolve().parent.parent / "weights"


def _filter_over_trial(acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: NDArray[Any], beta: float,
                       use_mag: bool = True) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # fmt: skip
    """The numba Madgwick filter over a whole trial ``(T, S, 3)`` from its TRIAD start: ``(q0 (S, 4), q (T, S, 4))``
    (MARG, or IMU without ``use_mag``; a zero field, the magnetometer off, gives a tilt-only start)."""
    acc, gyr, mag = (np.asarray(x, dtype=np.float64) for x in (acc, gyr, mag))
    q0 = initial_orientation(acc[0], mag[0], True)
    return q0, madgwick(acc, gyr, mag, dt, q0, beta=float(beta), use_mag=use_mag)


class _Detached(TorchEstimator):
    """Madgwick's filter on its own, its output corrected by a network (``q_filter ⊗ exp(r)``)."""

    weights_root = WEIGHTS

    def prepare(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                dt: NDArray[Any]) -> dict[str, NDArray[Any]]:  # fmt: skip
        """``q_filter`` ``(T, S, 4)``: the numba Madgwick MARG filter over the trial, from its TRIAD start."""
        return {"q_filter": _filter_over_trial(acc, gyr, mag, dt, self.filter_beta)[1]}

    def reset(self, spec: TrialSpec) -> None:
        super().reset(spec)
        self._stream = MadgwickMARG(beta=float(self.filter_beta))
        self._stream.reset(spec)

    def prepare_step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                     dt: float) -> dict[str, NDArray[Any]]:  # fmt: skip
        """``q_filter`` ``(S, 4)`` of one sample, from the streaming twin of :meth:`prepare`."""
        return {"q_filter": self._stream.step(np.asarray(acc, np.float64), np.asarray(gyr, np.float64),
                                              np.asarray(mag, np.float64), dt)}  # fmt: skip


class LSTM_MG_DETACH(_Detached):  # noqa: N801 - named as the estimator it registers
    """LSTM-MG-detach: an LSTM over all segments' MARG and filter orientations corrects Madgwick's output."""

    name = "lstm-mg-detach"

    def __init__(self, hidden: int = 64, layers: int = 1, filter_beta: float = 0.041, weights: str | None = None,
                 allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, hidden=hidden, layers=layers)
        self.hidden, self.layers, self.filter_beta = hidden, layers, filter_beta
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return DetachedLSTM(len(segments), int(self.hidden), int(self.layers), config.dropout)


class TGCN_MG_DETACH(_Detached):  # noqa: N801
    """TGCN-MG-detach: graph convolutions and a per-segment GRU correct Madgwick's output."""

    name = "tgcn-mg-detach"

    def __init__(self, graph_hidden: int = 16, hidden: int = 16, filter_beta: float = 0.041,
                 weights: str | None = None, allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, graph_hidden=graph_hidden, hidden=hidden)
        self.graph_hidden, self.hidden, self.filter_beta = graph_hidden, hidden, filter_beta
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return DetachedTGCN(segment_set(segments).parents, int(self.graph_hidden), int(self.hidden), config.dropout)


class _Feedback(TorchEstimator):
    """The corrected orientation is the filter's state at the next step; filter and network trained together.

    Stabilisers (constructor keywords): ``max_angle_deg`` bounds each component of the fed-back residual (None:
    unbounded; the default 0.01° per sample is a quarter of the filter's own correction step ``β·dt`` ≈ 0.04°,
    so the filter's pull always wins and the loop stays stable, ``docs/cff.md``), ``tbptt`` truncates
    back-propagation through the state every that many samples (None, the default: never within a training
    window; truncated at 20, the loop learned nudges whose drift it was never blamed for),
    ``learn_gain`` trains the filter gain ``beta`` with the network (started at ``filter_beta``), ``output_path``
    adds an output correction that is not fed back (:class:`baselines.cff.networks.FeedbackCFF`; False: the
    paper's network, the estimate is the state).
    """

    weights_root = WEIGHTS
    kind = "lstm"

    def __init__(self, hidden: int = 32, graph_hidden: int = 16, filter_beta: float = 0.041,
                 learn_gain: bool = True, max_angle_deg: float | None = 0.01, tbptt: int | None = None,
                 output_path: bool = True, weights: str | None = None,
                 allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, hidden=hidden, graph_hidden=graph_hidden)
        if not isinstance(output_path, bool):
            raise ParameterError(f"{self.name}: output_path must be true or false, got {output_path!r}")
        self.hidden, self.graph_hidden, self.filter_beta = hidden, graph_hidden, filter_beta
        self.learn_gain, self.max_angle_deg, self.tbptt = learn_gain, max_angle_deg, tbptt
        self.output_path = output_path
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def prepare_training(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                         dt: NDArray[Any]) -> dict[str, NDArray[Any]]:  # fmt: skip
        """``q_start`` ``(T, S, 4)``: the state the loop would start sample ``t`` from if it were the plain filter
        (the TRIAD start at ``t = 0``, then the numba Madgwick MARG output of ``t − 1``). A training window starts
        there instead of at a TRIAD of its first sample: from TRIAD, nudges that speed up the filter's convergence
        lower a short window's loss and bias a whole trial's steady state (validation 8.37 → 15.58° on MTw in one
        epoch, `docs/cff.md`). A whole trial starts at ``q_start[0]``, the TRIAD start, as in inference."""
        q0, q = _filter_over_trial(acc, gyr, mag, dt, self.filter_beta)
        return {"q_start": np.concatenate([q0[None], q[:-1]], axis=0)}

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        max_angle = None if self.max_angle_deg is None else math.radians(float(self.max_angle_deg))
        return FeedbackCFF(self.kind, len(segments), segment_set(segments).parents, int(self.hidden),
                           int(self.graph_hidden), config.dropout, float(self.filter_beta), bool(self.learn_gain),
                           max_angle, None if self.tbptt is None else int(self.tbptt),
                           config.use_magnetometer, self.output_path)  # fmt: skip


class LSTM_MG_FEEDBACK(_Feedback):  # noqa: N801
    """LSTM-MG-feedback: the LSTM's corrected orientation is fed back into Madgwick's state every step."""

    name, kind = "lstm-mg-feedback", "lstm"


class TGCN_MG_FEEDBACK(_Feedback):  # noqa: N801
    """TGCN-MG-feedback: the T-GCN's corrected orientation is fed back into Madgwick's state every step."""

    name, kind = "tgcn-mg-feedback", "tgcn"


class _DetachedIMU(_Detached):
    """The detached hybrid on Madgwick's IMU-only filter (``madgwick-imu``: gravity corrections only, TRIAD start
    when the magnetometer is on), the magnetometer still an input of the network.

    Options (constructor keywords): ``features`` ``"parent"`` (default: the readings, the filter's orientation and
    each segment's filter orientation in its parent's frame, 6D) or ``"world"`` (``lstm-mg-detach``'s features);
    ``offset_path`` (default on) adds the slow per-trial offset path, a causal running mean of per-sample offset
    proposals with time constant ``offset_tau_s`` (s, finite; a very long one is the cumulative mean), applied as
    ``q_filter ⊗ exp(c + m_t) ⊗ exp(r_t)``. The defaults measured best on validation (docs/cff.md).
    """

    def _check_options(self) -> None:
        if self.features not in FEATURES:
            raise ParameterError(f"{self.name}: features must be one of {list(FEATURES)}, got {self.features!r}")
        if not isinstance(self.offset_path, bool):
            raise ParameterError(f"{self.name}: offset_path must be true or false, got {self.offset_path!r}")
        tau = self.offset_tau_s
        if isinstance(tau, bool) or not isinstance(tau, int | float) or not (0 < tau < math.inf):
            # Finite: the provenance JSON holds no inf (a very long one, e.g. 1e6 s, is the cumulative mean).
            raise ParameterError(f"{self.name}: offset_tau_s must be a finite number of seconds > 0 (1e6: the "
                                 f"cumulative mean of the trial), got {tau!r}")  # fmt: skip

    def _tau(self) -> float | None:
        return float(self.offset_tau_s) if self.offset_path else None

    def prepare(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any],
                dt: NDArray[Any]) -> dict[str, NDArray[Any]]:  # fmt: skip
        """``q_filter`` ``(T, S, 4)``: the numba Madgwick IMU filter over the trial, from its TRIAD start."""
        return {"q_filter": _filter_over_trial(acc, gyr, mag, dt, self.filter_beta, use_mag=False)[1]}

    def reset(self, spec: TrialSpec) -> None:
        TorchEstimator.reset(self, spec)
        self._stream = MadgwickIMU(beta=float(self.filter_beta))
        self._stream.reset(spec)


class LSTM_MI_DETACH(_DetachedIMU):  # noqa: N801
    """LSTM-MI-detach: the LSTM of ``lstm-mg-detach`` correcting Madgwick's IMU-only output."""

    name = "lstm-mi-detach"

    def __init__(self, hidden: int = 64, layers: int = 1, filter_beta: float = 0.033, features: str = "parent",
                 offset_path: bool = True, offset_tau_s: float = 30.0, weights: str | None = None,
                 allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, hidden=hidden, layers=layers)
        self.hidden, self.layers, self.filter_beta = hidden, layers, filter_beta
        self.features, self.offset_path, self.offset_tau_s = features, offset_path, offset_tau_s
        self.weights, self.allow_other_dataset = weights, allow_other_dataset
        self._check_options()

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return DetachedLSTM(len(segments), int(self.hidden), int(self.layers), config.dropout,
                            parents=segment_set(segments).parents, features=self.features,
                            offset_tau=self._tau())  # fmt: skip


class TGCN_MI_DETACH(_DetachedIMU):  # noqa: N801
    """TGCN-MI-detach: the T-GCN of ``tgcn-mg-detach`` correcting Madgwick's IMU-only output."""

    name = "tgcn-mi-detach"

    def __init__(self, graph_hidden: int = 16, hidden: int = 16, filter_beta: float = 0.033,
                 features: str = "parent", offset_path: bool = True, offset_tau_s: float = 30.0,
                 weights: str | None = None, allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, graph_hidden=graph_hidden, hidden=hidden)
        self.graph_hidden, self.hidden, self.filter_beta = graph_hidden, hidden, filter_beta
        self.features, self.offset_path, self.offset_tau_s = features, offset_path, offset_tau_s
        self.weights, self.allow_other_dataset = weights, allow_other_dataset
        self._check_options()

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return DetachedTGCN(segment_set(segments).parents, int(self.graph_hidden), int(self.hidden), config.dropout,
                            features=self.features, offset_tau=self._tau())  # fmt: skip


CFF = ("lstm-mg-detach", "tgcn-mg-detach", "lstm-mg-feedback", "tgcn-mg-feedback")
#: The detached hybrids on the IMU-only filter (tested in tests/test_cff_mi.py: their untrained output is
#: ``madgwick-imu``'s, not ``madgwick-marg``'s).
CFF_MI = ("lstm-mi-detach", "tgcn-mi-detach")
