"""Oracle tests of :mod:`imubench.rotations` against ``scipy.spatial.transform.Rotation``.

scipy is an independent implementation; its quaternions are scalar LAST ``(x, y, z, w)`` while imubench's are
scalar first ``(w, x, y, z)``. Both rotate the body (segment) frame into the world frame (``R.apply(v)`` is
``q ⊗ v ⊗ q*``). Equality is asserted to 1e-9 on quaternions (up to sign where only the rotation is defined).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from imubench import rotations as rot

TOL = 1e-9
SETTINGS = settings(max_examples=200, deadline=None)

coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
raw4 = st.tuples(coord, coord, coord, coord).map(np.array)
raw3 = st.tuples(coord, coord, coord).map(np.array)


@st.composite
def unit_quats(draw: st.DrawFn) -> np.ndarray:
    """Unit quaternions ``(4,)``, including hypothesis' edge values (axis-aligned, w = 0, ...)."""
    q = draw(raw4)
    assume(np.linalg.norm(q) > 1e-3)
    return q / np.linalg.norm(q)


@st.composite
def vectors(draw: st.DrawFn, min_norm: float = 1e-3) -> np.ndarray:
    v = draw(raw3)
    assume(np.linalg.norm(v) > min_norm)
    return v


def to_scipy(q: np.ndarray) -> Rotation:
    """imubench ``(w, x, y, z)`` -> scipy Rotation (scalar last)."""
    return Rotation.from_quat(np.asarray(q)[..., [1, 2, 3, 0]])


def from_scipy(r: Rotation) -> np.ndarray:
    """scipy Rotation -> imubench ``(w, x, y, z)``."""
    return r.as_quat()[..., [3, 0, 1, 2]]


def assert_same_rotation(p: np.ndarray, q: np.ndarray, atol: float = TOL) -> None:
    """``p`` and ``q`` are the same rotation: equal up to the sign ambiguity ``q ~ -q``."""
    p, q = np.broadcast_arrays(np.asarray(p, float), np.asarray(q, float))
    d = np.minimum(np.linalg.norm(p - q, axis=-1), np.linalg.norm(p + q, axis=-1))
    assert np.all(d <= atol), f"max distance {d.max()}"


def angle_between(u: np.ndarray, v: np.ndarray) -> float:
    return float(np.arctan2(np.linalg.norm(np.cross(u, v)), np.dot(u, v)))


rng_global = np.random.default_rng(20240501)


def random_quats(shape: tuple[int, ...], rng: np.random.Generator = rng_global) -> np.ndarray:
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --- products, rotation of vectors, matrices --------------------------------------------------------------


@SETTINGS
@given(unit_quats(), unit_quats())
def test_multiply_matches_scipy_composition(p: np.ndarray, q: np.ndarray) -> None:
    # scipy's R(p) * R(q) applies q first, then p: the Hamilton product p ⊗ q.
    assert_same_rotation(rot.multiply(p, q), from_scipy(to_scipy(p) * to_scipy(q)))


@SETTINGS
@given(raw4, raw4)
def test_multiply_is_the_hamilton_product_for_any_norm(p: np.ndarray, q: np.ndarray) -> None:
    # Exact signs, not just the rotation: compare with the quaternion matrix form L(p) @ q.
    w, x, y, z = p
    left = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
    np.testing.assert_allclose(rot.multiply(p, q), left @ q, atol=TOL, rtol=0)


@SETTINGS
@given(unit_quats(), raw3)
def test_rotate_matches_scipy_apply(q: np.ndarray, v: np.ndarray) -> None:
    np.testing.assert_allclose(rot.rotate(q, v), to_scipy(q).apply(v), atol=TOL, rtol=0)
    np.testing.assert_allclose(rot.rotate_inverse(q, v), to_scipy(q).inv().apply(v), atol=TOL, rtol=0)
    np.testing.assert_allclose(rot.rotate_inverse(q, rot.rotate(q, v)), v, atol=TOL, rtol=0)


@SETTINGS
@given(unit_quats())
def test_to_matrix_matches_scipy(q: np.ndarray) -> None:
    m = rot.to_matrix(q)
    np.testing.assert_allclose(m, to_scipy(q).as_matrix(), atol=TOL, rtol=0)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=TOL, rtol=0)
    assert np.linalg.det(m) == pytest.approx(1.0, abs=TOL)


@SETTINGS
@given(raw4)
def test_to_matrix_normalises_first(q: np.ndarray) -> None:
    assume(np.linalg.norm(q) > 1e-3)
    np.testing.assert_allclose(rot.to_matrix(3.7 * q), to_scipy(q).as_matrix(), atol=TOL, rtol=0)


@SETTINGS
@given(unit_quats())
def test_from_matrix_matches_scipy_and_round_trips(q: np.ndarray) -> None:
    m = to_scipy(q).as_matrix()
    out = rot.from_matrix(m)
    assert out[0] >= 0.0
    assert np.linalg.norm(out) == pytest.approx(1.0, abs=TOL)
    assert_same_rotation(out, q)
    assert_same_rotation(out, from_scipy(Rotation.from_matrix(m)))
    np.testing.assert_allclose(rot.to_matrix(out), m, atol=TOL, rtol=0)


def test_from_matrix_on_half_turns_and_identity() -> None:
    # Every Shepperd branch: trace largest (identity) and each diagonal entry largest (half-turns).
    cases = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    expected = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    np.testing.assert_allclose(rot.from_matrix(np.stack(cases)), expected, atol=TOL, rtol=0)


# --- exponential / logarithm maps -------------------------------------------------------------------------


@SETTINGS
@given(st.tuples(*[st.floats(-4.0, 4.0, allow_nan=False)] * 3).map(np.array))
def test_from_rotvec_matches_scipy(r: np.ndarray) -> None:
    out = rot.from_rotvec(r)
    assert np.linalg.norm(out) == pytest.approx(1.0, abs=TOL)
    assert_same_rotation(out, from_scipy(Rotation.from_rotvec(r)))


@SETTINGS
@given(unit_quats())
def test_to_rotvec_matches_scipy(q: np.ndarray) -> None:
    r = rot.to_rotvec(q)
    angle = np.linalg.norm(r)
    assert 0.0 <= angle <= np.pi + TOL
    assert_same_rotation(rot.from_rotvec(r), q)
    if angle < np.pi - 1e-6:  # at exactly π the sign of the axis is a free choice
        np.testing.assert_allclose(r, to_scipy(q).as_rotvec(), atol=TOL, rtol=0)


@pytest.mark.parametrize("angle", [0.0, 1e-15, 1e-10, 1e-7, 1e-6, 2e-6, 1e-3])
def test_rotvec_maps_are_exact_for_tiny_angles(angle: float) -> None:
    axis = np.array([0.3, -0.5, 0.81])
    axis = axis / np.linalg.norm(axis)
    r = angle * axis
    q = rot.from_rotvec(r)
    np.testing.assert_allclose(q, from_scipy(Rotation.from_rotvec(r)), atol=1e-15, rtol=0)
    np.testing.assert_allclose(rot.to_rotvec(q), r, atol=angle * 1e-9 + 1e-300, rtol=0)


@SETTINGS
@given(vectors(), st.floats(-3.0, 3.0, allow_nan=False))
def test_from_axis_angle_matches_scipy(axis: np.ndarray, angle: float) -> None:
    r = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle)
    assert_same_rotation(rot.from_axis_angle(axis, angle), from_scipy(r))


def test_from_axis_angle_rejects_zero_axis() -> None:
    with pytest.raises(ValueError, match="zero"):
        rot.from_axis_angle(np.zeros(3), 1.0)


@SETTINGS
@given(st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 3).map(np.array))
def test_from_euler_xyz_is_intrinsic_xyz(angles: np.ndarray) -> None:
    assert_same_rotation(rot.from_euler_xyz(angles), from_scipy(Rotation.from_euler("XYZ", angles)))


# --- interpolation ------------------------------------------------------------------------------------------


@SETTINGS
@given(unit_quats(), unit_quats(), st.floats(0.0, 1.0))
def test_slerp_matches_scipy(q0: np.ndarray, q1: np.ndarray, t: float) -> None:
    r0, r1 = to_scipy(q0), to_scipy(q1)
    assume((r0.inv() * r1).magnitude() < np.pi - 1e-3)  # the shorter arc is ambiguous at a half-turn
    expected = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))([t])[0]
    out = rot.slerp(q0, q1, t)
    assert np.linalg.norm(out) == pytest.approx(1.0, abs=TOL)
    assert_same_rotation(out, from_scipy(expected))


def test_slerp_endpoints_and_shorter_arc() -> None:
    q0, q1 = random_quats((50,)), random_quats((50,))
    assert_same_rotation(rot.slerp(q0, q1, 0.0), q0)
    assert_same_rotation(rot.slerp(q0, q1, 1.0), q1)
    # -q1 is the same rotation: the interpolation must not take the long way round.
    assert_same_rotation(rot.slerp(q0, -q1, 0.5), rot.slerp(q0, q1, 0.5))
    # Identical endpoints (sin θ = 0 branch).
    assert_same_rotation(rot.slerp(q0, q0, 0.3), q0)
    # Per-element t broadcasts over the leading axes.
    t = np.linspace(0.0, 1.0, 50)
    expected = np.stack([rot.slerp(a, b, s) for a, b, s in zip(q0, q1, t, strict=True)])
    np.testing.assert_allclose(rot.slerp(q0, q1, t), expected, atol=TOL, rtol=0)


# --- constructions from vectors -----------------------------------------------------------------------------


@SETTINGS
@given(vectors(), vectors())
def test_from_two_vectors_is_the_shortest_arc(u: np.ndarray, v: np.ndarray) -> None:
    uh, vh = u / np.linalg.norm(u), v / np.linalg.norm(v)
    theta = angle_between(uh, vh)
    # Within ~1e-4 rad of antiparallel, see test_from_two_vectors_nearly_antiparallel below.
    assume(theta < np.pi - 1e-4 or theta == np.pi)
    q = rot.from_two_vectors(u, v)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=TOL)
    np.testing.assert_allclose(rot.rotate(q, uh), vh, atol=TOL, rtol=0)
    # Shortest arc: the rotation angle is the angle between u and v (so its axis is ⟂ to both).
    assert 2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0])) == pytest.approx(theta, abs=TOL)


def test_from_two_vectors_antiparallel_gives_a_half_turn() -> None:
    u = np.array([[1.0, 0, 0], [0, 2.0, 0], [0.3, -0.4, 5.0], [1.0, 1.0, 1.0]])
    q = rot.from_two_vectors(u, -u)
    np.testing.assert_allclose(rot.rotate(q, u), -u, atol=TOL, rtol=0)
    np.testing.assert_allclose(q[:, 0], 0.0, atol=TOL)
    np.testing.assert_allclose(np.sum(q[:, 1:] * u, axis=-1), 0.0, atol=TOL)  # axis ⟂ u
    # Broadcasting: one u against many v, with one antiparallel entry among them.
    v = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    q = rot.from_two_vectors(np.array([1.0, 0.0, 0.0]), v)
    np.testing.assert_allclose(rot.rotate(q, np.array([1.0, 0.0, 0.0])), v, atol=TOL, rtol=0)


@pytest.mark.parametrize("deficit", [1e-5, 3e-5])
def test_from_two_vectors_nearly_antiparallel(deficit: float) -> None:
    u = np.array([1.0, 0.0, 0.0])
    v = np.array([-np.cos(deficit), np.sin(deficit), 0.0])
    np.testing.assert_allclose(rot.rotate(rot.from_two_vectors(u, v), u), v, atol=TOL, rtol=0)


def test_from_two_vectors_rejects_zero_vectors() -> None:
    with pytest.raises(ValueError, match="zero"):
        rot.from_two_vectors(np.zeros(3), np.ones(3))


def ground_field(dip_rad: float) -> np.ndarray:
    """Undisturbed Earth field in NWU (norm 1): north component and, for a positive dip, a downward one."""
    return np.array([np.cos(dip_rad), 0.0, -np.sin(dip_rad)])


@SETTINGS
@given(unit_quats(), st.floats(-1.3, 1.3), st.floats(0.2, 3.0))
def test_from_acc_mag_recovers_a_known_orientation(q: np.ndarray, dip: float, g: float) -> None:
    # Noise-free readings in the segment frame of a segment at rest with orientation q.
    acc = g * rot.rotate_inverse(q, rot.WORLD_UP)
    mag = 0.7 * rot.rotate_inverse(q, ground_field(dip))
    out = rot.from_acc_mag(acc, mag)
    assert_same_rotation(out, q, atol=1e-9)
    assert out[0] >= 0.0


def test_from_acc_mag_batched_and_errors() -> None:
    q = random_quats((20, 3))
    acc = rot.rotate_inverse(q, rot.WORLD_UP)
    mag = rot.rotate_inverse(q, ground_field(np.radians(67.0)))
    assert_same_rotation(rot.from_acc_mag(acc, mag), q)
    # Level, field pointing north and down: the identity.
    assert_same_rotation(rot.from_acc_mag([0, 0, 1.0], ground_field(1.0)), rot.identity())
    with pytest.raises(ValueError):
        rot.from_acc_mag([0, 0, 1.0], [0, 0, -1.0])  # field parallel to gravity
    with pytest.raises(ValueError):
        rot.from_acc_mag([0, 0, 0.0], [1.0, 0, 0])


@SETTINGS
@given(vectors(min_norm=1e-2))
def test_from_acc_maps_acc_to_up_with_zero_heading(acc: np.ndarray) -> None:
    a = acc / np.linalg.norm(acc)
    assume(abs(a[0]) < 0.99)  # segment x axis near vertical: heading undefined
    q = rot.from_acc(acc)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=TOL)
    np.testing.assert_allclose(rot.rotate(q, a), rot.WORLD_UP, atol=TOL, rtol=0)
    assert rot.heading(q) == pytest.approx(0.0, abs=TOL)
    x_world = rot.rotate(q, [1.0, 0.0, 0.0])
    assert x_world[1] == pytest.approx(0.0, abs=TOL) and x_world[0] > 0


def test_from_acc_undoes_a_pure_tilt() -> None:
    # A tilt with no heading (about a horizontal axis) is recovered exactly from gravity alone.
    tilt = rot.from_axis_angle([np.cos(0.4), np.sin(0.4), 0.0], 0.9)
    tilt_no_yaw = rot.from_acc(rot.rotate_inverse(tilt, rot.WORLD_UP))
    np.testing.assert_allclose(
        rot.rotate_inverse(tilt_no_yaw, rot.WORLD_UP), rot.rotate_inverse(tilt, rot.WORLD_UP), atol=TOL, rtol=0
    )
    assert rot.from_acc(np.array([[0, 0, 2.0]])) == pytest.approx(np.array([[1.0, 0, 0, 0]]), abs=TOL)
    with pytest.raises(ValueError):
        rot.from_acc(np.zeros(3))


# --- sign, norm, inverse ----------------------------------------------------------------------------------


@SETTINGS
@given(unit_quats())
def test_canonical(q: np.ndarray) -> None:
    c = rot.canonical(q)
    assert c[0] >= -1e-12  # |w| <= 1e-12 counts as zero: the next non-zero entry decides the sign
    lead = c[np.argmax(np.abs(c) > 1e-12)]
    assert lead > 0.0
    assert np.array_equal(c, q) or np.array_equal(c, -q)
    np.testing.assert_array_equal(rot.canonical(-q), c)


def test_canonical_breaks_w_zero_ties_by_first_nonzero() -> None:
    q = np.array([[0.0, -1.0, 0, 0], [0.0, 0.0, -0.6, 0.8], [0.0, 0.0, 0.6, -0.8], [-1.0, 0, 0, 0]])
    expected = np.array([[0.0, 1.0, 0, 0], [0.0, 0.0, 0.6, -0.8], [0.0, 0.0, 0.6, -0.8], [1.0, 0, 0, 0]])
    np.testing.assert_array_equal(rot.canonical(q), expected)


def test_normalize() -> None:
    q = np.array([[2.0, 0, 0, 0], [1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(rot.normalize(q), [[1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]], atol=TOL)
    np.testing.assert_allclose(rot.norm(rot.normalize(random_quats((5, 2)) * 3)), 1.0, atol=TOL)


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf])
def test_normalize_rejects_zero_or_non_finite_norm_naming_the_index(bad: float) -> None:
    q = random_quats((3, 2))
    q[1, 0, 1:] = 0.0
    q[1, 0, 0] = bad
    with pytest.raises(ValueError, match=r"\(1, 0\)"):
        rot.normalize(q)


def test_normalize_leaves_input_untouched() -> None:
    q = np.array([3.0, 0.0, 4.0, 0.0])
    rot.normalize(q)
    np.testing.assert_array_equal(q, [3.0, 0.0, 4.0, 0.0])


@SETTINGS
@given(raw4)
def test_inverse(q: np.ndarray) -> None:
    assume(np.linalg.norm(q) > 1e-3)
    np.testing.assert_allclose(rot.multiply(q, rot.inverse(q)), rot.identity(), atol=TOL, rtol=0)
    np.testing.assert_allclose(rot.multiply(rot.inverse(q), q), rot.identity(), atol=TOL, rtol=0)
    u = q / np.linalg.norm(q)
    np.testing.assert_allclose(rot.inverse(u), rot.conjugate(u), atol=TOL, rtol=0)
    assert_same_rotation(rot.inverse(u), from_scipy(to_scipy(u).inv()))


def test_inverse_rejects_zero_norm() -> None:
    with pytest.raises(ValueError):
        rot.inverse(np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0]]))


def test_identity_and_conjugate() -> None:
    assert rot.identity((2, 3)).shape == (2, 3, 4)
    np.testing.assert_array_equal(rot.identity(), [1.0, 0, 0, 0])
    np.testing.assert_array_equal(rot.conjugate([0.1, 0.2, -0.3, 0.4]), [0.1, -0.2, 0.3, -0.4])


# --- heading, angular velocity ----------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:Gimbal lock")
@SETTINGS
@given(unit_quats())
def test_heading_matches_scipy_yaw(q: np.ndarray) -> None:
    yaw, pitch, _ = to_scipy(q).as_euler("ZYX")  # R = Rz(yaw)·Ry(pitch)·Rx(roll)
    assume(abs(pitch) < np.pi / 2 - 1e-3)  # x axis near vertical: heading undefined
    d = np.angle(np.exp(1j * (rot.heading(q) - yaw)))
    assert d == pytest.approx(0.0, abs=TOL)


@pytest.mark.parametrize("angle", [-3.0, -1.0, 0.0, 0.5, 2.0, 3.1])
def test_heading_of_a_rotation_about_world_z(angle: float) -> None:
    # A heading change composed on top of a tilt about the segment x axis (which keeps x horizontal).
    q = rot.multiply(rot.from_axis_angle([0, 0, 1.0], angle), rot.from_axis_angle([1.0, 0, 0], 0.7))
    assert rot.heading(q) == pytest.approx(angle, abs=TOL)


@SETTINGS
@given(
    unit_quats(),
    st.tuples(*[st.floats(-20.0, 20.0, allow_nan=False)] * 3).map(np.array),
    st.sampled_from([50.0, 60.0, 100.0, 285.7]),
)
def test_angular_velocity_recovers_a_constant_body_rate(q0: np.ndarray, omega: np.ndarray, fs: float) -> None:
    t = np.arange(12) / fs
    q = rot.multiply(q0, rot.from_rotvec(t[:, None] * omega))  # q(t) = q0 ⊗ exp(ω t), ω in the body frame
    w = rot.angular_velocity(q, fs)
    assert w.shape == (12, 3)
    np.testing.assert_allclose(w, np.broadcast_to(omega, w.shape), atol=1e-9 * max(fs, 1.0), rtol=0)


def test_angular_velocity_shapes_and_sign_invariance() -> None:
    fs, omega = 60.0, np.array([0.5, -2.0, 1.0])
    t = np.arange(30) / fs
    q0 = random_quats((4,))
    q = rot.multiply(q0[None], rot.from_rotvec(t[:, None, None] * omega))  # (T, S, 4)
    q[::3] *= -1.0  # sign flips between samples do not change the rotation
    w = rot.angular_velocity(q, fs)
    assert w.shape == (30, 4, 3)
    np.testing.assert_allclose(w, np.broadcast_to(omega, w.shape), atol=1e-9, rtol=0)


# --- shapes, broadcasting, errors -------------------------------------------------------------------------


def test_leading_dims_broadcast() -> None:
    p, q = random_quats((5, 1)), random_quats((1, 3))
    out = rot.multiply(p, q)
    assert out.shape == (5, 3, 4)
    for i in range(5):
        for j in range(3):
            np.testing.assert_allclose(out[i, j], rot.multiply(p[i, 0], q[0, j]), atol=TOL, rtol=0)
    v = rng_global.normal(size=(7, 3))
    assert rot.rotate(q[0, 0], v).shape == (7, 3)
    assert rot.rotate(random_quats((2, 1)), v).shape == (2, 7, 3)
    assert rot.to_matrix(random_quats((2, 5))).shape == (2, 5, 3, 3)
    assert rot.from_matrix(np.broadcast_to(np.eye(3), (4, 2, 3, 3))).shape == (4, 2, 4)
    assert rot.to_rotvec(random_quats((6, 2))).shape == (6, 2, 3)
    assert rot.from_rotvec(np.zeros((6, 2, 3))).shape == (6, 2, 4)
    assert rot.heading(random_quats((3, 4))).shape == (3, 4)
    assert rot.slerp(random_quats((3,)), random_quats((3,)), 0.5).shape == (3, 4)
    # Batched results equal per-element ones (to scipy on the flattened batch).
    qs = random_quats((4, 6))
    np.testing.assert_allclose(
        rot.to_matrix(qs).reshape(-1, 3, 3), to_scipy(qs.reshape(-1, 4)).as_matrix(), atol=TOL, rtol=0
    )


def test_from_acc_mag_broadcasts_acc_against_mag() -> None:
    q = random_quats((5,))
    mag = rot.rotate_inverse(q, ground_field(1.0))
    out = rot.from_acc_mag(np.array([0, 0, 1.0]), mag)
    assert out.shape == (5, 4)
    np.testing.assert_allclose(rot.rotate(out, mag)[:, 1], 0.0, atol=TOL)  # field has no west component


@pytest.mark.parametrize(
    "call",
    [
        lambda: rot.multiply(np.ones(3), np.ones(4)),
        lambda: rot.multiply(np.ones((2, 4)), np.ones((2, 5))),
        lambda: rot.conjugate(np.ones((2, 3))),
        lambda: rot.normalize(np.ones(3)),
        lambda: rot.rotate(np.ones(3), np.ones(3)),
        lambda: rot.rotate(rot.identity(), np.ones(4)),
        lambda: rot.to_matrix(np.ones((3, 3))),
        lambda: rot.from_matrix(np.eye(4)),
        lambda: rot.from_matrix(np.ones((3, 4))),
        lambda: rot.from_rotvec(np.ones(4)),
        lambda: rot.to_rotvec(np.ones(3)),
        lambda: rot.from_two_vectors(np.ones(2), np.ones(3)),
        lambda: rot.from_acc(np.ones(4)),
        lambda: rot.heading(np.ones(3)),
    ],
)
def test_wrong_last_axis_raises_value_error(call) -> None:  # noqa: ANN001
    with pytest.raises(ValueError):
        call()
