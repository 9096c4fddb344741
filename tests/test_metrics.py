"""Tests of :mod:`imubench.metrics`: QAD against scipy, BROAD's heading/inclination split, RelQAD, summaries.

Quaternions are ``(w, x, y, z)`` rotating segment to world (NWU); scipy's are scalar last ``(x, y, z, w)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from imubench import metrics as M
from imubench import rotations as rot

TOL = 1e-9
SETTINGS = settings(max_examples=200, deadline=None)

coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quats(draw: st.DrawFn) -> np.ndarray:
    q = np.array(draw(st.tuples(coord, coord, coord, coord)))
    assume(np.linalg.norm(q) > 1e-3)
    return q / np.linalg.norm(q)


angles = st.floats(-np.pi, np.pi, allow_nan=False)


def to_scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def oracle_qad(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return (to_scipy(p).inv() * to_scipy(q)).magnitude()


RNG = np.random.default_rng(7)


def random_quats(shape: tuple[int, ...]) -> np.ndarray:
    q = RNG.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


Z = np.array([0.0, 0.0, 1.0])


# --- QAD --------------------------------------------------------------------------------------------------


@SETTINGS
@given(unit_quats(), unit_quats())
def test_qad_matches_scipy(p: np.ndarray, q: np.ndarray) -> None:
    assert M.qad(p, q) == pytest.approx(oracle_qad(p, q), abs=TOL)
    assert M.qad(p, q, degrees=True) == pytest.approx(np.degrees(oracle_qad(p, q)), abs=1e-7)


@SETTINGS
@given(unit_quats(), unit_quats(), st.floats(0.1, 10.0))
def test_qad_is_sign_and_scale_invariant_and_symmetric(p: np.ndarray, q: np.ndarray, k: float) -> None:
    d = M.qad(p, q)
    assert 0.0 <= d <= np.pi
    for a, b in [(-p, q), (p, -q), (-p, -q), (k * p, q), (p, -k * q), (q, p)]:
        assert M.qad(a, b) == pytest.approx(d, abs=TOL)


@SETTINGS
@given(unit_quats())
def test_qad_is_zero_for_equal_inputs(q: np.ndarray) -> None:
    assert M.qad(q, q) == pytest.approx(0.0, abs=1e-15)
    assert M.qad(q, -q) == pytest.approx(0.0, abs=1e-15)


@SETTINGS
@given(unit_quats(), st.tuples(coord, coord, coord))
def test_qad_is_pi_for_a_half_turn(q: np.ndarray, axis: tuple[float, float, float]) -> None:
    assume(np.linalg.norm(axis) > 1e-3)
    half_turn = rot.multiply(rot.from_axis_angle(np.array(axis), np.pi), q)
    assert M.qad(half_turn, q) == pytest.approx(np.pi, abs=TOL)
    assert M.qad(half_turn, q, degrees=True) == pytest.approx(180.0, abs=1e-7)


@pytest.mark.parametrize("angle", [1e-7, 1e-6, 1e-5, 3e-3])
def test_qad_is_exact_for_tiny_angles(angle: float) -> None:
    # The arccos form fails this: at 1e-7 rad, 2·arccos(cos(5e-8)) is off by ~1 %.
    # (A random reference carries ~1e-16 rounding in each component, which bounds how small the angle can be.)
    q_ref = random_quats((20,))
    axis = RNG.normal(size=(20, 3))
    q_est = rot.multiply(rot.from_axis_angle(axis, angle), q_ref)
    np.testing.assert_allclose(M.qad(q_est, q_ref), angle, rtol=1e-6, atol=0)
    np.testing.assert_allclose(M.qad(q_est, q_ref, degrees=True), np.degrees(angle), rtol=1e-6, atol=0)


@pytest.mark.parametrize("angle", [1e-15, 1e-12, 1e-10, 1e-8])
def test_qad_is_exact_for_tiny_angles_from_identity(angle: float) -> None:
    axis = np.array([[1.0, 0, 0], [0, 0.6, 0.8], [0.48, 0.6, 0.64]])
    q_est = np.concatenate([np.full((3, 1), np.cos(angle / 2)), np.sin(angle / 2) * axis], axis=-1)
    np.testing.assert_allclose(M.qad(q_est, rot.identity((3,))), angle, rtol=1e-6, atol=0)
    np.testing.assert_allclose(M.qad(rot.identity(), q_est), angle, rtol=1e-6, atol=0)


def test_qad_near_pi_is_accurate() -> None:
    q_ref = random_quats((20,))
    for angle in [np.pi - 1e-7, np.pi - 1e-4]:
        q_est = rot.multiply(rot.from_axis_angle([0.2, 0.9, -0.1], angle), q_ref)
        np.testing.assert_allclose(M.qad(q_est, q_ref), angle, rtol=0, atol=1e-12)


def test_qad_broadcasts_and_propagates_nan() -> None:
    q_ref = random_quats((4, 3))
    q_est = random_quats((6, 4, 3))
    out = M.qad(q_est, q_ref)
    assert out.shape == (6, 4, 3)
    expected = oracle_qad(q_est.reshape(-1, 4), np.tile(q_ref, (6, 1, 1)).reshape(-1, 4))
    np.testing.assert_allclose(out.reshape(-1), expected, atol=TOL)
    q_est[1, 2, 0] = np.nan
    out = M.qad(q_est, q_ref)
    assert np.isnan(out[1, 2, 0]) and np.isfinite(np.delete(out.reshape(-1), 1 * 12 + 2 * 3)).all()
    with pytest.raises(ValueError):
        M.qad(np.ones(3), np.ones(3))


# --- the compiled kernel against the array formulas ------------------------------------------------------


def array_unit(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def array_qad(q_est: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """QAD as numpy array expressions (what the compiled kernel evaluates per sample)."""
    a, b = np.broadcast_arrays(array_unit(q_est), array_unit(q_ref))
    b = b * np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return 4.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def array_heading_inclination(q_est: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w, x, y, z = np.abs(np.moveaxis(rot.multiply(array_unit(q_est), rot.conjugate(array_unit(q_ref))), -1, 0))
    return (2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w), 2.0 * np.arctan2(z, w),
            2.0 * np.arctan2(np.sqrt(x * x + y * y), np.sqrt(w * w + z * z)))  # fmt: skip


def test_compiled_errors_equal_the_array_formulas_bit_for_bit() -> None:
    q_est = RNG.normal(size=(60, 7, 4)) * RNG.uniform(0.01, 100.0, size=(60, 7, 1))
    q_ref = RNG.normal(size=(60, 7, 4))
    q_est[3, 2] = np.nan
    q_ref[5, 1, 0] = np.nan
    q_est[7, 3] = 0.0  # zero quaternion: NaN, as 0/0 in numpy
    q_ref[9] = -q_est[9]  # antipodal: the same rotation
    q_est[11] = q_ref[11]
    q_est[13, :, 1:] = 1e-9 * q_ref[13, :, 1:]  # near-identity and tiny components
    with np.errstate(invalid="ignore", divide="ignore"):
        want = (array_qad(q_est, q_ref), *array_heading_inclination(q_est, q_ref))
        bcast = (array_qad(q_est, q_ref[0]), *array_heading_inclination(q_est, q_ref[0]))
        q32 = q_est.astype(np.float32)  # float32 estimates are computed on in float64, as stored
        want32 = (array_qad(q32, q_ref), *array_heading_inclination(q32, q_ref))
    for degrees in (False, True):
        scale = np.degrees if degrees else (lambda x: x)
        np.testing.assert_array_equal(M.qad(q_est, q_ref, degrees=degrees), scale(want[0]))
        for got, w in zip(M.heading_inclination(q_est, q_ref, degrees=degrees), want[1:], strict=True):
            np.testing.assert_array_equal(got, scale(w))
        for got, w in zip(M.orientation_errors(q_est, q_ref, degrees=degrees), want, strict=True):
            np.testing.assert_array_equal(got, scale(w))
        for got, w in zip(M.orientation_errors(q32, q_ref, degrees=degrees), want32, strict=True):
            np.testing.assert_array_equal(got, scale(w))
    for got, w in zip(M.orientation_errors(q_est, q_ref[0]), bcast, strict=True):
        assert got.shape == (60, 7)
        np.testing.assert_array_equal(got, w)
    one = M.orientation_errors(q_est[0, 0], q_ref[0, 0], degrees=True)  # a single pair: numpy scalars
    assert all(isinstance(x, np.float64) for x in one)
    assert one[0] == np.degrees(array_qad(q_est[0, 0], q_ref[0, 0]))
    assert M.qad(np.empty((0, 4)), np.empty((0, 4))).shape == (0,)
    with pytest.raises(ValueError):
        M.orientation_errors(np.ones(3), np.ones(3))


# --- heading / inclination --------------------------------------------------------------------------------


@SETTINGS
@given(unit_quats(), angles)
def test_pure_heading_error(q_ref: np.ndarray, angle: float) -> None:
    # A rotation about world z applied on top of the reference: e = q_est ⊗ q_ref⁻¹ = Rz(angle).
    q_est = rot.multiply(rot.from_axis_angle(Z, angle), q_ref)
    total, head, incl = M.heading_inclination(q_est, q_ref)
    assert head == pytest.approx(abs(angle), abs=TOL)
    assert total == pytest.approx(abs(angle), abs=TOL)
    assert incl == pytest.approx(0.0, abs=TOL)


@SETTINGS
@given(unit_quats(), st.floats(-np.pi + 1e-6, np.pi - 1e-6), st.floats(0.0, 2 * np.pi))
def test_pure_inclination_error(q_ref: np.ndarray, angle: float, azimuth: float) -> None:
    # (At exactly 180° of inclination e_w = e_z = 0 and BROAD's heading is undefined.)
    axis = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])  # horizontal
    q_est = rot.multiply(rot.from_axis_angle(axis, angle), q_ref)
    total, head, incl = M.heading_inclination(q_est, q_ref)
    assert head == pytest.approx(0.0, abs=TOL)
    assert incl == pytest.approx(abs(angle), abs=TOL)
    assert total == pytest.approx(abs(angle), abs=TOL)


@SETTINGS
@given(unit_quats(), unit_quats())
def test_heading_inclination_identity_and_ranges(q_est: np.ndarray, q_ref: np.ndarray) -> None:
    total, head, incl = M.heading_inclination(q_est, q_ref)
    assert total == pytest.approx(M.qad(q_est, q_ref), abs=TOL)
    assert 0.0 <= head <= np.pi and 0.0 <= incl <= np.pi and 0.0 <= total <= np.pi
    # BROAD's split: |e_w| = cos(total/2) = cos(heading/2)·cos(inclination/2).
    assert np.cos(total / 2) == pytest.approx(np.cos(head / 2) * np.cos(incl / 2), abs=TOL)
    # Heading then inclination: e = e_incl ⊗ e_head with e_head about z, e_incl about a horizontal axis.
    assert max(head, incl) <= total + TOL


@SETTINGS
@given(unit_quats(), unit_quats(), angles)
def test_heading_inclination_invariant_to_world_rotation_about_z(
    q_est: np.ndarray, q_ref: np.ndarray, gamma: float
) -> None:
    # The same trial expressed in another z-up world (e.g. ENU instead of NWU: gamma = -π/2).
    r = rot.from_axis_angle(Z, gamma)
    before = M.heading_inclination(q_est, q_ref)
    after = M.heading_inclination(rot.multiply(r, q_est), rot.multiply(r, q_ref))
    np.testing.assert_allclose(after, before, atol=TOL, rtol=0)


def test_heading_inclination_enu_to_nwu() -> None:
    # ENU -> NWU is a rotation of the world by +90° about z: x_NWU = y_ENU (north), y_NWU = -x_ENU (west).
    enu_to_nwu = rot.from_matrix(np.array([[0.0, 1, 0], [-1.0, 0, 0], [0, 0, 1.0]]))
    np.testing.assert_allclose(rot.rotate(enu_to_nwu, [0.0, 1.0, 0.0]), [1.0, 0, 0], atol=TOL)
    q_est, q_ref = random_quats((50,)), random_quats((50,))
    np.testing.assert_allclose(
        M.heading_inclination(rot.multiply(enu_to_nwu, q_est), rot.multiply(enu_to_nwu, q_ref), degrees=True),
        M.heading_inclination(q_est, q_ref, degrees=True),
        atol=1e-7,
        rtol=0,
    )


def test_heading_inclination_degrees_and_shapes() -> None:
    q_est, q_ref = random_quats((5, 3)), random_quats((5, 3))
    rad = M.heading_inclination(q_est, q_ref)
    deg = M.heading_inclination(q_est, q_ref, degrees=True)
    for r, d in zip(rad, deg, strict=True):
        assert r.shape == (5, 3)
        np.testing.assert_allclose(d, np.degrees(r), atol=1e-12)


def test_error_quaternion_is_world_frame() -> None:
    q_ref = random_quats((10,))
    e_true = rot.from_axis_angle([0.3, -0.2, 0.9], 0.4)
    e = M.error_quaternion(rot.multiply(e_true, q_ref), q_ref)
    np.testing.assert_allclose(np.minimum(np.abs(e - e_true).max(-1), np.abs(e + e_true).max(-1)), 0.0, atol=TOL)


# --- RelQAD -----------------------------------------------------------------------------------------------


@SETTINGS
@given(unit_quats(), unit_quats(), st.integers(0, 3))
def test_rel_qad_invariant_to_a_rotation_of_each_whole_pose(r_est: np.ndarray, r_ref: np.ndarray, root: int) -> None:
    q_est, q_ref = random_quats((3, 4)), random_quats((3, 4))
    base = M.rel_qad(q_est, q_ref, root=root)
    assert base.shape == (3, 4)
    np.testing.assert_allclose(base[:, root], 0.0, atol=1e-12)
    # A common rotation of both poses, and even a different one per pose (global drift cancels).
    np.testing.assert_allclose(
        M.rel_qad(rot.multiply(r_est, q_est), rot.multiply(r_est, q_ref), root=root), base, atol=TOL, rtol=0
    )
    np.testing.assert_allclose(
        M.rel_qad(rot.multiply(r_est, q_est), rot.multiply(r_ref, q_ref), root=root), base, atol=TOL, rtol=0
    )


def test_rel_qad_matches_oracle_and_degrees() -> None:
    q_est, q_ref = random_quats((7, 5)), random_quats((7, 5))
    expected = np.empty((7, 5))
    for t in range(7):
        e = to_scipy(q_est[t, 0]).inv() * to_scipy(q_est[t])
        r = to_scipy(q_ref[t, 0]).inv() * to_scipy(q_ref[t])
        expected[t] = (e.inv() * r).magnitude()
    np.testing.assert_allclose(M.rel_qad(q_est, q_ref), expected, atol=TOL)
    np.testing.assert_allclose(M.rel_qad(q_est, q_ref, degrees=True), np.degrees(expected), atol=1e-7)
    np.testing.assert_allclose(M.relative_to_root(q_est, root=2)[:, 2], np.tile([1.0, 0, 0, 0], (7, 1)), atol=1e-12)


def test_rel_qad_accepts_negative_root() -> None:
    q_est, q_ref = random_quats((7, 5)), random_quats((7, 5))
    np.testing.assert_allclose(M.rel_qad(q_est, q_ref, root=-1), M.rel_qad(q_est, q_ref, root=4), atol=TOL)


# --- rms and pooled statistics ----------------------------------------------------------------------------


def test_rms_skips_nan_and_applies_masks() -> None:
    x = np.array([[3.0, np.nan], [4.0, 1.0], [np.nan, np.nan]])
    assert float(M.rms(x)) == pytest.approx(np.sqrt((9 + 16 + 1) / 3))
    np.testing.assert_allclose(M.rms(x, axis=0), [np.sqrt(12.5), 1.0])
    out = M.rms(x, axis=1)
    np.testing.assert_allclose(out[:2], [3.0, np.sqrt(8.5)])
    assert np.isnan(out[2])  # all-NaN row: NaN, no warning escalated to an error
    mask = np.array([True, False, True])
    assert float(M.rms(x, mask=mask[:, None])) == pytest.approx(3.0)
    assert np.isnan(M.rms(x, mask=np.zeros((3, 1), bool)))
    # The mask never changes the input.
    assert np.isnan(x[0, 1]) and x[1, 0] == 4.0


def test_rms_equals_numpy_on_random_data() -> None:
    x = RNG.normal(size=(100, 4))
    m = RNG.uniform(size=100) > 0.3
    assert float(M.rms(x, mask=m[:, None])) == pytest.approx(np.sqrt(np.mean(x[m] ** 2)), rel=1e-12)
    np.testing.assert_allclose(M.rms(x, axis=0), np.sqrt(np.mean(x**2, axis=0)), rtol=1e-12)


def test_rms_equals_nanmean_bit_for_bit() -> None:
    x = RNG.normal(size=(300, 5)) * 30.0
    x[RNG.uniform(size=x.shape) < 0.1] = np.nan
    x[:, 4] = np.nan  # an all-NaN column
    m = RNG.uniform(size=300) > 0.3
    for mask in (None, m[:, None], np.zeros((300, 1), bool)):
        masked = x if mask is None else np.where(np.broadcast_to(mask, x.shape), x, np.nan)
        for axis in (None, 0, 1):
            with M.quiet_nan():
                want = np.sqrt(np.nanmean(masked * masked, axis=axis))
            got = M.rms(x, mask, axis=axis)
            assert np.shape(got) == np.shape(want)
            np.testing.assert_array_equal(got, want)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.integers(0, 40), min_size=1, max_size=5),
    st.integers(1, 4),
    st.floats(0.0, 0.3),
    st.integers(0, 2**32 - 1),
)
def test_pooled_stats_equals_numpy_over_concatenated_arrays(
    lengths: list[int], n_seg: int, p_nan: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    chunks = [rng.gamma(2.0, 3.0, size=(t, n_seg)) for t in lengths]
    for c in chunks:
        c[rng.uniform(size=c.shape) < p_nan] = np.nan
    ps = M.PooledStats(n_segments=n_seg)
    for c in chunks:
        ps.add(c)
    allv = np.concatenate(chunks, axis=0)
    valid = allv[np.isfinite(allv)]
    assert ps.count == valid.size
    assert ps.n_nan == int(np.isnan(allv).sum())
    if valid.size == 0:
        assert np.isnan(ps.mean) and np.isnan(ps.std) and np.isnan(ps.rmse)
        return
    assert ps.mean == pytest.approx(valid.mean(), rel=1e-12)
    assert ps.std == pytest.approx(valid.std(), rel=1e-7, abs=1e-7)
    assert ps.rmse == pytest.approx(np.sqrt(np.mean(valid**2)), rel=1e-12)
    rows = ps.per_segment([f"seg{i}" for i in range(n_seg)])
    assert [r["segment"] for r in rows] == [f"seg{i}" for i in range(n_seg)]
    for s, row in enumerate(rows):
        col = allv[:, s][np.isfinite(allv[:, s])]
        if col.size == 0:
            assert np.isnan(row["qad_mean_deg"]) and np.isnan(row["qad_median_deg"])
            continue
        # Per-segment samples are kept in float32.
        assert row["qad_mean_deg"] == pytest.approx(col.mean(), rel=1e-6)
        assert row["qad_median_deg"] == pytest.approx(np.median(col), rel=1e-6)
        assert row["qad_p95_deg"] == pytest.approx(np.percentile(col, 95), rel=1e-6)


def test_pooled_stats_shape_checks_and_empty() -> None:
    ps = M.PooledStats(n_segments=3)
    assert np.isnan(ps.mean) and np.isnan(ps.std) and np.isnan(ps.rmse)
    assert all(np.isnan(r["qad_p95_deg"]) for r in ps.per_segment(["a", "b", "c"]))
    with pytest.raises(ValueError):
        ps.add(np.zeros((4, 2)))
    with pytest.raises(ValueError):
        ps.add(np.zeros(3))
    with pytest.raises(ValueError):
        ps.per_segment(["a", "b"])  # names must match the segment count


def test_pooled_stats_std_of_a_constant_is_zero() -> None:
    ps = M.PooledStats(n_segments=1)
    ps.add(np.full((1000, 1), 0.1))
    assert ps.std <= 1e-12


# --- summarize --------------------------------------------------------------------------------------------


def constant_error_trial(t: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference ``(T, 3, 4)`` and estimates with known constant errors per segment (degrees).

    Segment 0: 10° about world z (pure heading); 1: 20° about a horizontal axis (pure inclination);
    2: exact. Returns ``(q_est, q_ref, errors_deg)``.
    """
    q_ref = random_quats((t, 3))
    errs = np.array([10.0, 20.0, 0.0])
    e = np.stack(
        [
            rot.from_axis_angle(Z, np.radians(10.0)),
            rot.from_axis_angle([np.cos(1.0), np.sin(1.0), 0.0], np.radians(20.0)),
            rot.identity(),
        ]
    )
    return rot.multiply(e[None], q_ref), q_ref, errs


def test_summarize_on_constant_errors() -> None:
    q_est, q_ref, errs = constant_error_trial()
    out = M.summarize(q_est, q_ref, segments=["pelvis", "thigh", "shank"])
    assert out["n_samples"] == 40 and out["n_nan"] == 0
    assert out["qad_mean_deg"] == pytest.approx(errs.mean(), abs=1e-9)
    assert out["qad_std_deg"] == pytest.approx(errs.std(), abs=1e-7)
    assert out["qad_median_deg"] == pytest.approx(10.0, abs=1e-9)
    assert out["qad_p95_deg"] == pytest.approx(np.percentile(np.repeat(errs, 40), 95), abs=1e-9)
    assert out["rmse_total_deg"] == pytest.approx(np.sqrt(np.mean(errs**2)), abs=1e-9)
    assert out["rmse_heading_deg"] == pytest.approx(np.sqrt(100.0 / 3), abs=1e-9)
    assert out["rmse_inclination_deg"] == pytest.approx(np.sqrt(400.0 / 3), abs=1e-9)
    rows = out["per_segment"]
    assert [r["segment"] for r in rows] == ["pelvis", "thigh", "shank"]
    for row, err in zip(rows, errs, strict=True):
        for key in ("qad_mean_deg", "qad_median_deg", "qad_p95_deg"):
            assert row[key] == pytest.approx(err, abs=1e-4)  # float32 storage


def test_summarize_mask_selects_rmse_samples_only() -> None:
    q_est, q_ref, errs = constant_error_trial()
    mask = np.ones(40, bool)
    mask[30:] = False
    # Outside the mask, a large 90° heading error on every segment.
    q_est[30:] = rot.multiply(rot.from_axis_angle(Z, np.pi / 2), q_ref[30:])
    out = M.summarize(q_est, q_ref, mask=mask)
    assert [r["segment"] for r in out["per_segment"]] == ["s0", "s1", "s2"]
    assert out["rmse_total_deg"] == pytest.approx(np.sqrt(np.mean(errs**2)), abs=1e-9)
    assert out["rmse_heading_deg"] == pytest.approx(np.sqrt(100.0 / 3), abs=1e-9)
    # QAD statistics pool every sample, masked or not (the paper's figure).
    pooled = np.concatenate([np.repeat(errs, 30), np.full(30, 90.0)])
    assert out["qad_mean_deg"] == pytest.approx(pooled.mean(), abs=1e-9)
    assert out["qad_std_deg"] == pytest.approx(pooled.std(), abs=1e-7)
    assert out["per_segment"][2]["qad_mean_deg"] == pytest.approx((30 * 0 + 10 * 90.0) / 40, abs=1e-4)
    with pytest.raises(ValueError):
        M.summarize(q_est, q_ref, mask=np.ones(39, bool))


def test_summarize_skips_and_counts_nan_reference() -> None:
    q_est, q_ref, errs = constant_error_trial()
    q_ref[:5, 1] = np.nan  # 5 samples of segment 1 (the 20° one) have no reference
    out = M.summarize(q_est, q_ref)
    assert out["n_nan"] == 5
    pooled = np.concatenate([np.full(40, 10.0), np.full(35, 20.0), np.zeros(40)])
    assert out["qad_mean_deg"] == pytest.approx(pooled.mean(), abs=1e-9)
    assert out["per_segment"][1]["qad_mean_deg"] == pytest.approx(20.0, abs=1e-4)
    assert np.isfinite(out["rmse_total_deg"]) and np.isfinite(out["rmse_inclination_deg"])
    assert out["rmse_total_deg"] == pytest.approx(np.sqrt((40 * 100 + 35 * 400) / 115), abs=1e-9)


def test_summarize_rejects_bad_shapes() -> None:
    q = random_quats((10,))  # (T, 4): no segment axis
    with pytest.raises(ValueError):
        M.summarize(q, q)
    with pytest.raises(ValueError):
        M.summarize(random_quats((10, 2)), random_quats((10, 3)))
