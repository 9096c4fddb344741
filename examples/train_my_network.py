"""Train your own network with the suite's pipeline, then evaluate it like any estimator.

    python examples/train_my_network.py [--scale small] [--epochs 3]

A learned estimator derives from ``imubench.training.TorchEstimator``: its constructor keywords are its
hyperparameters (plus ``weights``), ``build_module`` returns a torch module with the pipeline's contract
``forward(inputs, state) -> (quat (B, T, S, 4), state)``. Here: a per-segment GRU over each sensor's own nine
channels (no whole-body fusion), trained with the paper's recipe for a few epochs on the small MTw dataset.
"""

from __future__ import annotations

import argparse
from typing import Any

import torch
from torch import nn

import imubench
from imubench.training import TorchEstimator, TrainConfig, train
from imubench.training.layers import Dense, Recurrent, decode, output_head


class PerSegmentNet(nn.Module):
    """Each segment on its own: dense layer, GRU, orientation (weights shared across segments)."""

    def __init__(self, hidden: int, dropout: float, output: str):
        super().__init__()
        self.output = output
        self.input = Dense(9, hidden, dropout)
        self.rnn = Recurrent("gru", hidden, hidden, 1, dropout)
        self.head = output_head(hidden, 1, output)

    def forward(self, inputs: dict[str, torch.Tensor], state: Any = None) -> tuple[torch.Tensor, Any]:
        x = torch.cat([inputs["acc"], inputs["gyr"], inputs["mag"]], dim=-1)  # (B, T, S, 9)
        b, t, s, _ = x.shape
        valid = inputs["valid"].repeat_interleave(s, dim=0)
        seq = x.permute(0, 2, 1, 3).reshape(b * s, t, 9)  # one sequence per (trial, segment)
        h, state = self.rnn(self.input(seq, valid), valid, state)
        raw = self.head(h).reshape(b, s, t, -1).permute(0, 2, 1, 3)
        return decode(raw, self.output), state


@imubench.register_estimator("per-segment-gru", version="0.1", family="user", reference="examples/")
class PerSegmentGRU(TorchEstimator):
    """A per-segment GRU (no whole-body fusion), trained with imubench's pipeline."""

    name = "per-segment-gru"

    def __init__(self, hidden: int = 16, weights: str | None = None, allow_other_dataset: bool = False):
        self.hidden, self.weights, self.allow_other_dataset = hidden, weights, allow_other_dataset

    def build_module(self, segments: tuple[str, ...], config: TrainConfig) -> nn.Module:
        return PerSegmentNet(int(self.hidden), config.dropout, config.output)


def main(scale: str = "small", epochs: int = 3, out: str | None = None) -> dict[str, Any]:
    """Train, check and evaluate; returns the provenance's training block and the test QAD."""
    outcome = train("per-segment-gru", "synth-mtwawinda", TrainConfig(epochs=epochs), scale=scale, out_dir=out)
    est = imubench.make_estimator("per-segment-gru", weights=str(outcome.weights_path))
    ds = imubench.load_dataset("synth-mtwawinda", scale=scale)
    print(imubench.check_estimator(est, dataset=ds, max_samples=120))
    result = imubench.evaluate(est, ds, split="test")
    print(f"per-segment-gru: test QAD {result.summary['qad_mean_deg']:.2f} deg "
          f"(weights {outcome.weights_path}, provenance {outcome.provenance_path})")  # fmt: skip
    return {"training": outcome.provenance["training"], "qad": result.summary["qad_mean_deg"]}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scale", default="small")
    parser.add_argument("--epochs", type=int, default=3)
    args = parser.parse_args()
    main(scale=args.scale, epochs=args.epochs)
