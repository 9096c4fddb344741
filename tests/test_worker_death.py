"""A worker process that dies mid-evaluation is an EvaluationError naming the unfinished jobs, not joblib's."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench.harness import EvaluationError, evaluate


class DiesOnSecondTrial(ToyTilt):
    """Correct on every trial but the second, where its worker process exits without a word."""

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN201
        if len(acc) == self.fatal_length:
            os._exit(3)
        return super().estimate(acc, gyr, mag, dt)


def test_a_dying_worker_is_an_evaluation_error(tmp_path: Path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=4)
    est = DiesOnSecondTrial()
    est.fatal_length = toy.trial(toy.split("test")[1]).n_samples
    with pytest.raises(EvaluationError, match="a worker process died"):
        evaluate(est, toy, jobs=2, progress=False, stream_check=False, out_dir=tmp_path / "out")
