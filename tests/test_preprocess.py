"""Pre-processing functions on constructed inputs with known answers."""

import numpy as np
import pytest

from imubench import rotations as rot
from imubench.data import preprocess as pp


def _quadratic(T: int = 300) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(T) / 100.0
    x = np.stack([1 + 2 * t - 3 * t**2, t**2, -t], axis=-1)[:, None, :].repeat(2, axis=1)
    return t, x


def test_interpolation_fills_quadratic_gaps_exactly_and_respects_limits():
    _, x = _quadratic()
    valid = np.ones(x.shape[0], bool)
    valid[:6] = False  # leading gap (linear extrapolation, exact for the linear channel)
    valid[50:80] = False  # 30 samples: filled
    valid[120:151] = False  # 31 samples: too long
    valid[-4:] = False  # trailing gap: left missing
    filled, still = pp.interpolate_missing(np.where(valid[:, None, None], x, 0.0), valid)
    assert np.allclose(filled[50:80], x[50:80], atol=1e-9)
    assert np.allclose(filled[:6, :, 2], x[:6, :, 2], atol=1e-12)
    assert still[120:151].all() and still[-4:].all() and not still[:120].any()
    assert np.isnan(filled[still]).all()


def test_interpolation_per_channel_mask_and_bad_input():
    _, x = _quadratic()
    valid = np.ones(x.shape[:2], bool)
    valid[10:20, 1] = False
    filled, still = pp.interpolate_missing(x * np.where(valid[..., None], 1, np.nan), valid)
    assert np.allclose(filled, x, atol=1e-9) and not still.any()
    with pytest.raises(ValueError, match="leading shape"):
        pp.interpolate_missing(x, np.ones(5, bool))
    with pytest.raises(TypeError, match="boolean"):
        pp.interpolate_missing(x, np.ones(x.shape[0]))


def test_uniform_times_and_resampling_vectors_from_jittered_stamps():
    rng = np.random.default_rng(0)
    ts = np.arange(301) / 100.0 + rng.normal(0, 1e-3, 301)
    ts = np.sort(ts)
    to = pp.uniform_times(ts[0], ts[-1], 60.0)
    assert np.allclose(np.diff(to), 1 / 60.0) and to[-1] <= ts[-1]
    y = np.stack([ts**2, 1 - ts], -1)
    out = pp.resample_vectors(ts, y, to)
    assert np.allclose(out, np.stack([to**2, 1 - to], -1), atol=1e-9)
    # A smooth non-polynomial signal is reproduced to cubic-interpolation accuracy.
    s = pp.resample_vectors(ts, np.sin(2 * np.pi * ts)[:, None], to)[:, 0]
    assert np.abs(s - np.sin(2 * np.pi * to)).max() < 1e-4
    with pytest.raises(ValueError, match="inside"):
        pp.resample_vectors(ts, y, np.array([ts[0] - 1.0]))


def test_resample_quats_constant_rate_rotation():
    ts = np.linspace(0, 2, 51)
    q = rot.from_axis_angle([0, 0, 1], 1.3 * ts)
    q[::2] *= -1  # sign flips must not matter
    to = pp.uniform_times(0, 2, 60)
    out = pp.resample_quats(ts, q[:, None], to)[:, 0]
    ref = rot.from_axis_angle([0, 0, 1], 1.3 * to)
    assert np.allclose(np.abs(np.sum(out * ref, -1)), 1.0, atol=1e-12)


def test_static_calibration_recovers_bias_norms_and_s2s():
    rng = np.random.default_rng(1)
    S, T = 3, 500
    s2s_true = rot.from_rotvec(rng.normal(0, 0.3, (S, 3)))
    pose = pp.npose(["pelvis", "right_upper_arm", "left_hand"])
    # The sensor frame is q_seg ⊗ s2s; at rest it reads up (9.81 m/s²) in its own frame.
    q_sens = rot.multiply(pose, s2s_true)
    acc = np.broadcast_to(rot.rotate_inverse(q_sens, [0, 0, 9.81]), (T, S, 3)) + rng.normal(0, 1e-3, (T, S, 3))
    bias = rng.normal(0, 0.05, (S, 3))
    gyr = bias + rng.normal(0, 1e-3, (T, S, 3))
    mag = np.broadcast_to(rot.rotate_inverse(q_sens, [30.0, 0, -40.0]), (T, S, 3))
    cal = pp.static_calibration(acc, gyr, mag, slice(0, 300))
    assert np.allclose(cal.gyr_bias, bias, atol=3e-4)
    assert np.allclose(cal.acc_norm, 9.81, rtol=1e-4) and np.allclose(cal.mag_norm, 50.0)
    a, g, m = pp.apply_calibration(acc, gyr, mag, cal)
    assert np.allclose(np.linalg.norm(a, axis=-1).mean(), 1.0, atol=1e-4)
    assert np.allclose(np.linalg.norm(m, axis=-1), 1.0)
    # With the true placement up to a heading error, the static method recovers pitch/roll exactly:
    yaw_error = rot.from_axis_angle([0, 0, 1], 0.2)
    est = pp.static_s2s(a[:300].mean(0), manual=rot.multiply(s2s_true, yaw_error), pose=pose)
    seg_up = pp.apply_s2s(a[:1], est)[0]
    assert np.allclose(
        seg_up / np.linalg.norm(seg_up, axis=-1, keepdims=True), rot.rotate_inverse(pose, [0, 0, 1]), atol=2e-3
    )
    exact = pp.static_s2s(a[:300].mean(0), manual=s2s_true, pose=pose)
    assert np.allclose(np.abs(np.sum(exact * s2s_true, -1)), 1.0, atol=1e-6)


def test_affine_calibration_and_trim():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(10, 2, 3))
    gain = np.eye(3) + rng.normal(0, 0.05, (2, 3, 3))
    off = rng.normal(size=(2, 3))
    meas = np.einsum("sij,tsj->tsi", gain, x) + off
    assert np.allclose(pp.apply_affine_calibration(meas, gain, off), x)
    assert pp.trim_calibration(600, 60.0) == slice(300, 600)
    with pytest.raises(ValueError, match="not longer"):
        pp.trim_calibration(300, 60.0)
