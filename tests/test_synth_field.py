"""The simulator's compiled kernels equal the vectorised numpy formulas they replace, bit for bit.

The committed datasets' identity depends on every bit the simulator produces, so these compare with
``np.array_equal`` (and the sign of zeros), not a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from imubench import rotations as rot
from imubench.data.synth.body import SKELETONS, Body, forward_kinematics
from imubench.data.synth.field import MU0_4PI_UT, MagneticField
from imubench.data.synth.sensors import _apply_gain, _gyr_acc_kernel, _rotate_inverse_kernel, _sensor_kernel


def _bits_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


def _numpy_field(f: MagneticField, p: np.ndarray) -> np.ndarray:
    """The straightforward formula: all dipoles at once with ``(..., D, 3)`` temporaries."""
    b = np.broadcast_to(f.earth, p.shape).copy()
    if f.positions.shape[0] == 0:
        return b
    r = p[..., None, :] - f.positions
    d2 = np.einsum("...i,...i->...", r, r)[..., None] + f.radius**2
    rm = np.einsum("...i,...i->...", r, f.moments)[..., None]
    contrib = (3.0 * r * rm / d2 - f.moments) / (d2 * np.sqrt(d2))
    return b + MU0_4PI_UT * contrib.sum(axis=-2)


@pytest.mark.parametrize("n_dipoles", [0, 1, 3, 16, 40])
def test_field_kernel_matches_numpy_formula(n_dipoles):
    rng = np.random.default_rng(n_dipoles)
    for shape in [(), (1,), (257,), (31, 17), (5, 4, 3)]:
        f = MagneticField(
            earth=44.0 * np.array([np.cos(0.93), 0.0, -np.sin(0.93)]),
            positions=rng.uniform(-4.0, 4.0, (n_dipoles, 3)),
            moments=rng.standard_normal((n_dipoles, 3)) * 10 ** rng.uniform(-1.0, 1.5, (n_dipoles, 1)),
            radius=float(rng.uniform(0.02, 0.2)),
        )
        p = rng.uniform(-4.0, 4.0, (*shape, 3))
        if n_dipoles and p.size:
            p.reshape(-1, 3)[0] = f.positions[0]  # on a source: only the softening radius keeps it finite
        if p.ndim > 1 and p.shape[0] > 1:
            p = p[::-1]  # a non-contiguous input
        got = f.at(p)
        assert _bits_equal(got, _numpy_field(f, p))


def test_field_rejects_points_without_three_coordinates():
    f = MagneticField(np.zeros(3), np.ones((2, 3)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="last axis 3"):
        f.at(np.zeros((4, 2)))


def _numpy_fk(body: Body, ch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics with :mod:`imubench.rotations` (the chain the compiled kernel replaces)."""
    model = body.model

    def elem(axis: str, angle: np.ndarray) -> np.ndarray:
        q = np.zeros((angle.shape[0], 4))
        q[:, 0] = np.cos(0.5 * angle)
        q[:, {"x": 1, "y": 2, "z": 3}[axis]] = np.sin(0.5 * angle)
        return q

    M, S = ch.shape[0], len(model.segments)
    quat, pos = np.empty((M, S, 4)), np.empty((M, S, 3))
    rad = np.deg2rad(ch[:, 3:])
    quat[:, 0] = rot.multiply(elem("z", rad[:, 0]), rot.multiply(elem("y", rad[:, 1]), elem("x", rad[:, 2])))
    pos[:, 0] = ch[:, :3]
    col = 3
    for i in range(1, S):
        q_local = rot.identity((M,))
        for n, d in enumerate(model.joints[i]):
            e = elem(d.axis, d.sign * rad[:, col])
            q_local = e if n == 0 else rot.multiply(q_local, e)
            col += 1
        p = model.parents[i]
        quat[:, i] = rot.multiply(quat[:, p], q_local)
        pos[:, i] = pos[:, p] + rot.rotate(quat[:, p], body.offsets[i])
    return quat, pos


@pytest.mark.parametrize("family", sorted(SKELETONS))
def test_forward_kinematics_kernel_matches_rotations(family):
    rng = np.random.default_rng(1)
    body = Body(SKELETONS[family], 1.83)
    C = len(body.model.channel_names())
    ch = rng.standard_normal((300, C)) * np.r_[[1.0, 1.0, 0.2], np.full(C - 3, 120.0)]
    ch[:3] = 0.0  # exact zeros in every product
    q, p = forward_kinematics(body, ch)
    q_ref, p_ref = _numpy_fk(body, ch)
    assert _bits_equal(q, q_ref) and _bits_equal(p, p_ref)


def test_sensor_kernels_match_rotations():
    rng = np.random.default_rng(2)
    M, S = 200, 7

    def quats(*shape: int) -> np.ndarray:
        return rot.normalize(rng.standard_normal((*shape, 4)))

    q_seg, s2s, q_slip = quats(M, S), quats(S), quats(M, S)
    p_seg, r, dp, wob = (rng.standard_normal(s) for s in ((M, S, 3), (S, 3), (M, S, 3), (M, S, 3)))
    q_sens, p_sens = np.empty((M, S, 4)), np.empty((M, S, 3))
    _sensor_kernel(q_seg, p_seg, s2s, q_slip, r, dp, wob, q_sens, p_sens)
    assert _bits_equal(q_sens, rot.multiply(q_seg, rot.multiply(s2s[None], q_slip)))
    assert _bits_equal(p_sens, p_seg + rot.rotate(q_seg, r[None] + dp) + wob)

    q_first, p_m, p_p = quats(S), p_sens + 1e-4 * rng.standard_normal((M, S, 3)), p_sens - 1e-4
    dq, acc = np.empty((M, S, 4)), np.empty((M, S, 3))
    step2, g = 2e-4**2, 9.80665
    _gyr_acc_kernel(q_sens, q_first, p_sens, p_m, p_p, step2, g, dq, acc)
    q_prev = np.concatenate([q_first[None], q_sens[:-1]], axis=0)
    assert _bits_equal(dq, rot.multiply(rot.conjugate(q_prev), q_sens))
    a_world = (p_p - 2.0 * p_sens + p_m) / step2
    assert _bits_equal(acc, rot.rotate_inverse(q_sens, a_world + g * np.array([0.0, 0.0, 1.0])))

    v = rng.standard_normal((M * S, 3))
    out = np.empty_like(v)
    _rotate_inverse_kernel(q_sens.reshape(-1, 4), v, out)
    assert _bits_equal(out, rot.rotate_inverse(q_sens.reshape(-1, 4), v))


def test_gain_kernel_matches_einsum():
    rng = np.random.default_rng(3)
    for M, S in [(0, 4), (1, 1), (500, 17)]:
        gain = np.eye(3)[None] + 0.05 * rng.standard_normal((S, 3, 3))
        x = rng.standard_normal((M, S, 3)) * 10 ** rng.uniform(-2.0, 2.0, (M, S, 1))
        x[:1] = -0.0
        assert _bits_equal(_apply_gain(gain, x), np.einsum("sij,msj->msi", gain, x))
