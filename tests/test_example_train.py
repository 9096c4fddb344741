"""examples/train_my_network.py: a user's own torch estimator trains on the pipeline and evaluates."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import imubench

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_my_network.py"


def test_a_users_network_trains_checks_and_evaluates(tmp_path):
    spec = importlib.util.spec_from_file_location("train_my_network", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    try:
        out = module.main(scale="small", epochs=2, out=str(tmp_path))
    finally:
        imubench.estimators.unregister_estimator("per-segment-gru")
    assert out["training"]["epochs_run"] == 2 and out["training"]["optimizer_steps"] == 4
    assert 0.0 < out["qad"] < 180.0
    assert (tmp_path / "per-segment-gru__synth-mtwawinda.pt").is_file()
