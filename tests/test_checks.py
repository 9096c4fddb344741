"""check_estimator: passes a conforming estimator and catches each deliberately broken one."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers_env import toy_file

import imubench
from imubench import rotations as rot
from imubench.data import Dataset
from imubench.estimators import TrialSpec, register_estimator, unregister_estimator
from imubench.estimators.checks import CheckReport, EstimatorCheckError, check_estimator

CHECKS = ["interface", "step_output", "estimate_output", "estimate_matches_step", "causality_step",
          "causality_estimate", "causality_prefix", "reset_determinism", "no_magnetometer", "no_reference"]  # fmt: skip


class GyroIntegrator:
    """Conforming: TRIAD start (tilt only without magnetometer), then gyro integration; ``estimate`` is the
    same loop."""

    def reset(self, spec: TrialSpec) -> None:
        self.q: np.ndarray | None = None
        self.use_mag = spec.use_magnetometer

    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        if self.q is None:
            self.q = rot.from_acc_mag(acc, mag) if self.use_mag else rot.from_acc(acc)
        else:
            self.q = rot.normalize(rot.multiply(self.q, rot.from_rotvec(gyr * dt)))
        return self.q

    def estimate(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: Any) -> np.ndarray:
        dts = np.broadcast_to(np.asarray(dt, dtype=np.float64), (acc.shape[0],))
        return np.stack([self.step(acc[k], gyr[k], mag[k], float(dts[k])) for k in range(acc.shape[0])])


class StepOnly(GyroIntegrator):
    estimate = None  # type: ignore[assignment]


class Acausal(GyroIntegrator):
    """``estimate`` levels every sample with the mean accelerometer of the whole trial (a look-ahead)."""

    def estimate(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: Any) -> np.ndarray:
        q = rot.from_acc_mag(acc.mean(axis=0), mag.mean(axis=0))
        return np.broadcast_to(q, (acc.shape[0], *q.shape)).copy()


class LateLookAhead(GyroIntegrator):
    """``estimate`` equals stepping until sample ``start``, then each output peeks 5 samples ahead (a look-ahead
    a short-prefix check never sees)."""

    start = 900

    def estimate(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: Any) -> np.ndarray:
        q = super().estimate(acc, gyr, mag, dt)
        ahead = np.minimum(np.arange(q.shape[0]) + 5, q.shape[0] - 1)
        late = np.arange(q.shape[0]) >= self.start
        q[late] = q[ahead[late]]
        return q


class Unseeded(GyroIntegrator):
    """Random start heading from an unseeded generator."""

    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        if self.q is None:
            yaw = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.random.default_rng().uniform(0, 1))
            self.q = rot.multiply(yaw, rot.from_acc_mag(acc, mag))
            return self.q
        return super().step(acc, gyr, mag, dt)


class StateSurvivesReset(GyroIntegrator):
    """``reset`` forgets to clear the orientation after the first trial."""

    def reset(self, spec: TrialSpec) -> None:
        self.use_mag = spec.use_magnetometer
        if not hasattr(self, "q"):
            self.q = None


class NeedsMagnetometer(GyroIntegrator):
    """Ignores ``spec.use_magnetometer`` and always starts from TRIAD, so zero mag readings break it."""

    def reset(self, spec: TrialSpec) -> None:
        super().reset(spec)
        self.use_mag = True


class EstimateDisagrees(GyroIntegrator):
    def estimate(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: Any) -> np.ndarray:
        tilt = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]), 1e-3)
        return rot.multiply(tilt, super().estimate(acc, gyr, mag, dt))


class WrongShape(StepOnly):
    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        return super().step(acc, gyr, mag, dt)[:, :3]


class NotUnit(StepOnly):
    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        return 2.0 * super().step(acc, gyr, mag, dt)


class Crashes(StepOnly):
    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        raise RuntimeError("boom")


class KeepsTheTrial(GyroIntegrator):
    """Cheats: opens the dataset file itself and keeps the trial (with its reference) around."""

    def __init__(self, path: Path):
        self.path = path

    def reset(self, spec: TrialSpec) -> None:
        super().reset(spec)
        ds = Dataset(self.path)
        self.trial = ds.trial(ds.split("test")[0])


def failed(report: CheckReport) -> set[str]:
    return {r.name for r in report.failures}


def test_a_conforming_estimator_passes_every_check() -> None:
    report = check_estimator(GyroIntegrator(), max_samples=200)
    assert [r.name for r in report.results] == CHECKS
    assert report.passed and not any(r.skipped for r in report.results)
    assert report["estimate_matches_step"].passed and "ok" in str(report)


def test_an_estimator_without_estimate_skips_those_checks() -> None:
    report = check_estimator(StepOnly(), max_samples=100)
    assert report.passed
    skipped = {r.name for r in report.results if r.skipped}
    assert skipped == {"estimate_output", "estimate_matches_step", "causality_estimate", "causality_prefix"}


def test_acausal_estimate_is_caught() -> None:
    report = check_estimator(Acausal(), max_samples=100, raise_on_failure=False)
    assert {"causality_estimate", "estimate_matches_step"} <= failed(report)
    assert "not causal" in report["causality_estimate"].detail
    assert report["causality_step"].passed


def test_non_deterministic_estimators_are_caught() -> None:
    for est in (Unseeded(), StateSurvivesReset()):
        report = check_estimator(est, max_samples=100, raise_on_failure=False)
        assert "reset_determinism" in failed(report), type(est).__name__
        assert "second run after reset() differs" in report["reset_determinism"].detail


def test_estimate_disagreeing_with_step_is_caught_alone() -> None:
    report = check_estimator(EstimateDisagrees(), max_samples=100, raise_on_failure=False)
    assert failed(report) == {"estimate_matches_step"}
    assert "differs from stepping" in report["estimate_matches_step"].detail


def test_wrong_shape_non_unit_and_crashing_outputs_are_caught() -> None:
    shape = check_estimator(WrongShape(), max_samples=50, raise_on_failure=False)
    assert "step_output" in failed(shape) and "(3, 3)" in shape["step_output"].detail
    assert shape["causality_step"].skipped and shape["reset_determinism"].skipped
    unit = check_estimator(NotUnit(), max_samples=50, raise_on_failure=False)
    assert failed(unit) == {"step_output"} and "not unit norm" in unit["step_output"].detail
    crash = check_estimator(Crashes(), max_samples=50, raise_on_failure=False)
    assert "raised RuntimeError: boom" in crash["step_output"].detail


def test_an_estimator_holding_reference_data_is_caught(tmp_path: Path) -> None:
    ds = toy_file(tmp_path / "toy.h5", n_segments=2, n_samples=40)
    report = check_estimator(KeepsTheTrial(ds.path), ds, raise_on_failure=False)
    assert failed(report) == {"no_reference"}
    assert "estimator.trial is a Trial" in report["no_reference"].detail


def test_the_error_lists_every_failed_check() -> None:
    with pytest.raises(EstimatorCheckError) as info:
        check_estimator(Acausal(), max_samples=100)
    message = str(info.value)
    assert "causality_estimate" in message and "estimate_matches_step" in message
    assert info.value.report.failures


def test_dataset_trials_and_registered_names(tmp_path: Path) -> None:
    ds = toy_file(tmp_path / "toy.h5", n_segments=2, n_samples=40, splits={"test": 3})
    register_estimator("test-gyro-integrator", GyroIntegrator)
    try:
        report = imubench.check_estimator("test-gyro-integrator", dataset=ds, trials=2, max_samples=30)
    finally:
        unregister_estimator("test-gyro-integrator")
    assert report.estimator == "test-gyro-integrator" and report.passed
    assert report.recordings == ["toy:subject00_walk_1[:30]", "toy:subject01_walk_1[:30]"]
    with pytest.raises(KeyError, match="unknown estimator"):
        check_estimator("test-gyro-integrater")


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="max_samples"):
        check_estimator(GyroIntegrator(), max_samples=2)
    with pytest.raises(ValueError, match="trials"):
        check_estimator(GyroIntegrator(), trials=0)


def test_an_estimator_that_needs_the_magnetometer_is_caught_alone() -> None:
    report = check_estimator(NeedsMagnetometer(), raise_on_failure=False)
    assert {r.name for r in report.failures} == {"no_magnetometer"}
    assert "TRIAD" in report["no_magnetometer"].detail


def test_a_look_ahead_starting_late_in_the_recording_is_caught() -> None:
    report = check_estimator(LateLookAhead(), raise_on_failure=False)  # the whole built-in recording
    assert failed(report) >= {"causality_prefix"}
    assert "cut after sample" in report["causality_prefix"].detail


def test_checks_run_one_by_one_or_skipped_by_name() -> None:
    from imubench.estimators import checks

    ctx = checks.check_context(GyroIntegrator(), max_samples=200)
    assert checks.run_check("causality_prefix", ctx).passed
    report = check_estimator(GyroIntegrator(), max_samples=200, skip=["no_magnetometer"])
    assert report["no_magnetometer"].skipped and report.passed
    with pytest.raises(KeyError, match="Did you mean 'no_reference'"):
        check_estimator(GyroIntegrator(), max_samples=200, skip=["no_refrence"])


def test_the_prefix_tolerance_admits_float32_drift_and_nothing_that_moves_a_score() -> None:
    from imubench import metrics
    from imubench.estimators.causality import PREFIX_ATOL, LookAheadError, prefix_check

    rng = np.random.default_rng(3)
    full = rot.normalize(rng.normal(size=(500, 2, 4)))
    drift = full + rng.uniform(-0.3, 0.3, size=full.shape) * PREFIX_ATOL  # last-digit float32 noise
    record = prefix_check(lambda k: drift[:k], full, [250, 499], "riann-like")
    assert 0 < record["max_abs_diff"] <= PREFIX_ATOL
    # the largest difference the check lets through is below the board's 0.01° resolution
    worst = rot.normalize(full + PREFIX_ATOL * np.sign(rng.normal(size=full.shape)))
    assert float(np.degrees(metrics.qad(worst, full)).max()) < 0.003
    peeked = full.copy()
    peeked[300, 1, 0] += 3 * PREFIX_ATOL  # an output at sample 300 that used a later sample
    with pytest.raises(LookAheadError, match=r"sample 300 \(segment 1\)"):
        prefix_check(lambda k: peeked[:k], full, [400], "peeker")
