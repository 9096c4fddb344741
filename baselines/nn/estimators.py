"""Estimator classes of the learned baselines: hyperparameters as constructor keywords, networks built on demand.

Hidden sizes are not published; they are chosen so that each model trains with the suite's ``cpu`` recipe
(batch 8, full trajectories, default scale) in about 30 minutes on 2 CPU cores, and wider than the first
shipped networks (32), which the issue's measurements showed to cost accuracy (docs/learned.md has the timings).
"""

from __future__ import annotations

from pathlib import Path

from torch import nn

from baselines.nn.networks import ComplementaryNet, ModelFreeNet, TGCNNet
from imubench.errors import ParameterError
from imubench.training import TorchEstimator, TrainConfig, positive_sizes, segment_set

WEIGHTS = Path(__file__).resolve().parent.parent / "weights"


class _Recurrent(TorchEstimator):
    """Model-free recurrent network: all segments' MARG readings in, all segments' orientations out."""

    weights_root = WEIGHTS
    cell = "lstm"

    def __init__(self, hidden: int = 64, layers: int = 2, weights: str | None = None,
                 allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, hidden=hidden, layers=layers)
        self.hidden, self.layers = hidden, layers
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return ModelFreeNet(len(segments), self.cell, int(self.hidden), int(self.layers), config.dropout,
                            config.output)  # fmt: skip


class LSTM(_Recurrent):
    """Model-free LSTM over all segments' MARG readings (the paper's default network)."""

    name, cell = "lstm", "lstm"


class GRU(_Recurrent):
    """Model-free GRU over all segments' MARG readings."""

    name, cell = "gru", "gru"


class TGCN(TorchEstimator):
    """Model-free T-GCN: graph convolutions over the skeleton, then a GRU per segment (shared weights)."""

    name = "tgcn"
    weights_root = WEIGHTS

    def __init__(self, graph_hidden: int = 16, hidden: int = 24, weights: str | None = None,
                 allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, graph_hidden=graph_hidden, hidden=hidden)
        self.graph_hidden, self.hidden = graph_hidden, hidden
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return TGCNNet(segment_set(segments).parents, int(self.graph_hidden), int(self.hidden), config.dropout,
                       config.output)  # fmt: skip


class _Complementary(TorchEstimator):
    """Hybrid-complementary: gyroscope integration blended with a network's global orientation.

    ``alpha`` is the initial importance of the network's global orientation (per segment, learned in training).
    0.02 per sample at 60 Hz is a time constant of 0.8 s, the suite's classical complementary filter's choice
    (``tau=1`` s gives 0.0165): long enough to smooth the accelerometer's motion errors, short enough to stop
    An untrained network is that classical filter. ``gate`` lets the network set the importance per sample
    (:class:`~baselines.nn.networks.ComplementaryNet`); ``gate=False`` is the earlier constant per segment.
    """

    weights_root = WEIGHTS
    cell = "lstm"

    def __init__(self, hidden: int = 64, layers: int = 2, alpha: float = 0.02, gate: bool = True,
                 weights: str | None = None, allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, hidden=hidden, layers=layers)
        self.hidden, self.layers, self.alpha, self.gate = hidden, layers, alpha, gate
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def backbone(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return ModelFreeNet(len(segments), self.cell, int(self.hidden), int(self.layers), config.dropout,
                            config.output, extra=int(bool(self.gate)))  # fmt: skip

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        if not 0.0 < float(self.alpha) < 1.0:
            raise ParameterError(f"{self.name}: parameter 'alpha' must be in (0, 1), got {self.alpha!r}")
        if not isinstance(self.gate, bool):  # the text "False" would otherwise be truthy
            raise ParameterError(f"{self.name}: parameter 'gate' must be true or false, got {self.gate!r}")
        return ComplementaryNet(self.backbone(segments, config), len(segments), float(self.alpha), bool(self.gate))


class COMP_LSTM(_Complementary):  # noqa: N801 - named as the estimator it registers
    """Hybrid-complementary LSTM: gyroscope integration blended with a model-free LSTM's orientation."""

    name, cell = "comp-lstm", "lstm"


class COMP_GRU(_Complementary):  # noqa: N801
    """Hybrid-complementary GRU: gyroscope integration blended with a model-free GRU's orientation."""

    name, cell = "comp-gru", "gru"


class COMP_TGCN(_Complementary):  # noqa: N801
    """Hybrid-complementary T-GCN: gyroscope integration blended with a T-GCN's orientation."""

    name = "comp-tgcn"

    def __init__(self, graph_hidden: int = 16, hidden: int = 24, alpha: float = 0.02, gate: bool = True,
                 weights: str | None = None, allow_other_dataset: bool = False):  # fmt: skip
        positive_sizes(self.name, graph_hidden=graph_hidden, hidden=hidden)
        self.graph_hidden, self.hidden, self.alpha, self.gate = graph_hidden, hidden, alpha, gate
        self.weights, self.allow_other_dataset = weights, allow_other_dataset

    def backbone(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return TGCNNet(segment_set(segments).parents, int(self.graph_hidden), int(self.hidden), config.dropout,
                       config.output, extra=int(bool(self.gate)))  # fmt: skip


LEARNED = ("lstm", "gru", "tgcn", "comp-lstm", "comp-gru", "comp-tgcn")
