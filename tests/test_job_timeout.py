"""A hanging estimator fails its trials with a clear time-limit error instead of hanging the evaluation."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench.errors import InputError
from imubench.harness import EvaluationError, evaluate


class HangsOnLongTrials(ToyTilt):
    """Correct, but never returns on trials of at least ``hang_from`` samples."""

    hang_from = 10**9

    def estimate(self, acc, gyr, mag, dt):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN201
        while len(acc) >= self.hang_from:
            time.sleep(0.05)
        return super().estimate(acc, gyr, mag, dt)


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_hanging_trial_fails_with_the_time_limit_and_the_rest_finish(tmp_path: Path, jobs: int) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=3)
    est = HangsOnLongTrials()
    est.hang_from = max(toy.trial(t).n_samples for t in toy.split("test"))
    t0 = time.monotonic()
    with pytest.raises(EvaluationError, match="ran past its time limit of 2 s") as info:
        evaluate(est, toy, jobs=jobs, progress=False, stream_check=False, out_dir=tmp_path / "o", job_timeout=2)
    assert time.monotonic() - t0 < 60
    assert 1 <= len(info.value.failures) < 3  # only the hanging trial(s); the others finished


def test_a_bad_time_limit_is_refused(tmp_path: Path) -> None:
    toy = make_toy_dataset(tmp_path / "toy.h5", n_test=1)
    with pytest.raises(InputError, match="job_timeout must be a positive number"):
        evaluate(ToyTilt(), toy, progress=False, out_dir=tmp_path / "o", job_timeout=0)
