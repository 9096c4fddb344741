"""The torch twins in :mod:`imubench.rotations_torch` agree with the float64 numpy reference and are differentiable.

Quaternions are ``(w, x, y, z)`` rotating segment to world (NWU world) on both sides.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from imubench import metrics as M
from imubench import rotations as R
from imubench import rotations_torch as T

TOL = 1e-9
RNG = np.random.default_rng(11)


def random_quats(shape: tuple[int, ...]) -> np.ndarray:
    q = RNG.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def special_quats() -> np.ndarray:
    """Identity, half-turns (w = 0), tiny rotations, negative w: the edge cases of every branch."""
    s = np.sqrt(0.5)
    return np.array(
        [
            [1.0, 0, 0, 0],
            [-1.0, 0, 0, 0],
            [0, 1.0, 0, 0],
            [0, 0, 1.0, 0],
            [0, 0, 0, 1.0],
            [0, -s, s, 0],
            [s, s, 0, 0],
            [-s, 0, 0, s],
            [np.cos(5e-8), np.sin(5e-8), 0, 0],
            [np.cos(1e-4), 0, 0, -np.sin(1e-4)],
            [0.5, -0.5, 0.5, -0.5],
            [-0.1, 0.7, -0.7, 0.1],
        ]
    )


def quats_batch() -> np.ndarray:
    """``(6, 50, 4)``-ish batch: random quaternions plus the special ones, in a 2-D leading shape."""
    q = np.concatenate([random_quats((288,)), special_quats()])
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q.reshape(6, 50, 4)


def t64(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.ascontiguousarray(x), dtype=torch.float64)


def assert_close(actual: torch.Tensor, expected: np.ndarray, atol: float = TOL) -> None:
    assert actual.dtype == torch.float64
    np.testing.assert_allclose(actual.detach().numpy(), expected, atol=atol, rtol=0)


# --- equality with the numpy reference (float64) ----------------------------------------------------------


def test_multiply_conjugate_normalize_match_numpy() -> None:
    p, q = quats_batch(), quats_batch()[:, ::-1]
    assert_close(T.multiply(t64(p), t64(q)), R.multiply(p, q))
    assert_close(T.multiply(t64(p[:, :1]), t64(q[:1])), R.multiply(p[:, :1], q[:1]))  # broadcasting
    assert_close(T.conjugate(t64(p)), R.conjugate(p))
    raw = RNG.normal(size=(7, 3, 4)) * 5
    assert_close(T.normalize(t64(raw)), R.normalize(raw))
    assert_close(T.normalize_strict(t64(raw)), R.normalize(raw))
    assert_close(T.canonical(t64(p)), R.canonical(p))
    assert_close(T.identity((2, 3), dtype=torch.float64), R.identity((2, 3)))


def test_rotate_and_matrices_match_numpy() -> None:
    q = quats_batch()
    v = RNG.normal(size=(6, 50, 3))
    assert_close(T.rotate(t64(q), t64(v)), R.rotate(q, v))
    assert_close(T.rotate_inverse(t64(q), t64(v)), R.rotate_inverse(q, v))
    assert_close(T.rotate(t64(q[0, 0]), t64(v)), R.rotate(q[0, 0], v))  # one q, many v
    assert_close(T.rotate(t64(q), t64(v[0, 0])), R.rotate(q, v[0, 0]))  # many q, one v
    assert_close(T.to_matrix(t64(q)), R.to_matrix(q))
    assert_close(T.to_matrix(t64(3.0 * q)), R.to_matrix(q))
    m = R.to_matrix(q)
    assert_close(T.from_matrix(t64(m)), R.from_matrix(m))
    assert_close(T.heading(t64(q)), R.heading(q))


def test_rotvec_maps_match_numpy() -> None:
    r = np.concatenate(
        [
            RNG.normal(size=(200, 3)) * 1.5,
            np.zeros((1, 3)),
            [[1e-9, 0, 0], [0, -3e-7, 2e-7], [0, 0, 1e-6], [0, 2e-6, 0], [np.pi, 0, 0], [0, 0, -3.0]],
        ]
    )
    assert_close(T.from_rotvec(t64(r)), R.from_rotvec(r))
    q = quats_batch()
    assert_close(T.to_rotvec(t64(q)), R.to_rotvec(q))
    assert_close(T.to_rotvec(T.from_rotvec(t64(r[-20:]))), R.to_rotvec(R.from_rotvec(r[-20:])))


def test_metrics_match_numpy() -> None:
    q_est, q_ref = quats_batch(), quats_batch()[::-1]
    for a, b in [(q_est, q_ref), (q_est, q_est), (q_est, -q_est), (q_est[:, :1], q_ref)]:
        assert_close(T.qad(t64(a), t64(b)), M.qad(a, b))
        assert_close(T.qad(t64(a), t64(b), degrees=True), M.qad(a, b, degrees=True), atol=1e-7)
        for mine, ref in zip(T.heading_inclination(t64(a), t64(b)), M.heading_inclination(a, b), strict=True):
            assert_close(mine, ref)
        for mine, ref in zip(
            T.heading_inclination(t64(a), t64(b), degrees=True), M.heading_inclination(a, b, degrees=True), strict=True
        ):
            assert_close(mine, ref, atol=1e-7)
        assert_close(T.error_quaternion(t64(a), t64(b)), M.error_quaternion(a, b))
    for root in (0, 3, 49):
        assert_close(T.relative_to_root(t64(q_est), root), M.relative_to_root(q_est, root))
        assert_close(T.rel_qad(t64(q_est), t64(q_ref), root=root), M.rel_qad(q_est, q_ref, root=root))
    assert_close(T.rel_qad(t64(q_est), t64(q_ref), degrees=True), M.rel_qad(q_est, q_ref, degrees=True), atol=1e-7)
    # Negative roots index from the end in the torch twin.
    assert_close(T.rel_qad(t64(q_est), t64(q_ref), root=-1), M.rel_qad(q_est, q_ref, root=49))


@pytest.mark.parametrize("angle", [1e-7, 1e-5, 0.3, np.pi - 1e-6])
def test_qad_is_exact_near_zero_and_pi(angle: float) -> None:
    q_ref = random_quats((30,))
    q_est = R.multiply(R.from_axis_angle(RNG.normal(size=(30, 3)), angle), q_ref)
    out = T.qad(t64(q_est), t64(q_ref)).numpy()
    np.testing.assert_allclose(out, angle, rtol=1e-6)
    np.testing.assert_allclose(out, M.qad(q_est, q_ref), atol=TOL, rtol=0)


settings_ = settings(max_examples=200, deadline=None)
coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@settings_
@given(st.tuples(coord, coord, coord, coord), st.tuples(coord, coord, coord, coord), st.tuples(coord, coord, coord))
def test_property_twins_equal_numpy(p: tuple, q: tuple, v: tuple) -> None:
    p, q, v = np.array(p), np.array(q), np.array(v)
    assume(np.linalg.norm(p) > 1e-3 and np.linalg.norm(q) > 1e-3)
    p, q = p / np.linalg.norm(p), q / np.linalg.norm(q)
    assert_close(T.multiply(t64(p), t64(q)), R.multiply(p, q))
    assert_close(T.rotate(t64(p), t64(v)), R.rotate(p, v))
    assert_close(T.from_matrix(t64(R.to_matrix(p))), R.from_matrix(R.to_matrix(p)))
    assert_close(T.to_rotvec(t64(p)), R.to_rotvec(p))
    assert_close(T.from_rotvec(t64(3 * v)), R.from_rotvec(3 * v))
    assert_close(T.qad(t64(p), t64(q)), M.qad(p, q))
    for mine, ref in zip(T.heading_inclination(t64(p), t64(q)), M.heading_inclination(p, q), strict=True):
        assert_close(mine, ref, atol=1e-8)  # heading is ill-conditioned near 180° of inclination


# --- 6D representation ------------------------------------------------------------------------------------


def test_6d_round_trip() -> None:
    q = quats_batch()
    d6 = T.to_6d(t64(q))
    assert d6.shape == (6, 50, 6)
    m = R.to_matrix(q)
    # The first two columns of R (the segment's x and y axes in the world frame).
    assert_close(d6, np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1))
    back = T.from_6d(d6)
    assert_close(back, R.from_matrix(T.matrix_from_6d(d6).numpy()))
    # The same rotation as q (for w ≈ 0 the sign of ±q is a free choice).
    assert_close(torch.minimum((back - t64(q)).abs().amax(-1), (back + t64(q)).abs().amax(-1)), np.zeros((6, 50)))
    assert_close(T.matrix_from_6d(d6), m)
    assert_close(T.matrix_to_6d(t64(m)), d6.numpy())


def test_6d_gram_schmidt_gives_a_rotation_for_any_input() -> None:
    x = t64(RNG.normal(size=(100, 6)) * 3)
    m = T.matrix_from_6d(x)
    eye = torch.eye(3, dtype=torch.float64).expand(100, 3, 3)
    assert_close(m.transpose(-1, -2) @ m, eye.numpy())
    assert_close(torch.linalg.det(m), np.ones(100))
    # b1 is a1's direction; b2 lies in the plane of a1 and a2, on a2's side.
    a1, a2 = x[:, :3], x[:, 3:]
    assert_close(m[..., :, 0], (a1 / a1.norm(dim=-1, keepdim=True)).numpy())
    assert ((m[..., :, 1] * a2).sum(-1) > 0).all()
    assert_close((torch.linalg.cross(a1, a2, dim=-1) * m[..., :, 1]).sum(-1), np.zeros(100))
    # to_6d(from_6d(x)) is the Gram-Schmidt projection, and projecting twice changes nothing.
    assert_close(T.to_6d(T.from_6d(x)), T.matrix_to_6d(m).numpy())
    assert_close(T.to_6d(T.from_6d(T.to_6d(T.from_6d(x)))), T.matrix_to_6d(m).numpy())


# --- autograd ---------------------------------------------------------------------------------------------


def _leaf(x: np.ndarray) -> torch.Tensor:
    return t64(x).clone().requires_grad_(True)


@pytest.mark.parametrize("same_sign", [True, False])
def test_qad_gradient_is_finite_at_zero_error(same_sign: bool) -> None:
    q = random_quats((8,))
    q_ref = t64(q if same_sign else -q)
    q_est = _leaf(q)
    out = T.qad(q_est, q_ref)
    assert float(out.detach().max()) < 1e-11
    out.sum().backward()
    assert torch.isfinite(q_est.grad).all()
    # Zero error is a minimum: the gradient is zero there.
    assert float(q_est.grad.abs().max()) < 1e-6
    # Also finite (and of magnitude about 2 per unit of angle) just next to it, where arccos would blow up.
    near = _leaf(R.multiply(R.from_axis_angle([0.1, 0.2, 0.3], 1e-9), q))
    T.qad(near, q_ref).sum().backward()
    assert torch.isfinite(near.grad).all() and float(near.grad.norm(dim=-1).max()) < 3.0


def test_qad_gradient_matches_finite_differences() -> None:
    a, b = _leaf(random_quats((5,)) * 1.3), _leaf(random_quats((5,)))
    assert torch.autograd.gradcheck(lambda x, y: T.qad(x, y), (a, b), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda x, y: T.qad(x, y, degrees=True), (a, b), eps=1e-6, atol=1e-4)
    s1, s2 = _leaf(random_quats((2, 4))), _leaf(random_quats((2, 4)))
    assert torch.autograd.gradcheck(lambda x, y: T.rel_qad(x, y, root=1), (s1, s2), eps=1e-6, atol=1e-6)


def test_heading_inclination_gradients() -> None:
    a, b = _leaf(random_quats((5,))), _leaf(random_quats((5,)))
    assert torch.autograd.gradcheck(lambda x, y: torch.stack(T.heading_inclination(x, y)), (a, b), eps=1e-6, atol=1e-6)
    # Finite at zero error and at a pure heading error (e_x = e_y = 0: the inclination's sqrt is at zero).
    q = random_quats((4,))
    for e in (R.identity(), R.from_axis_angle([0, 0, 1.0], 0.3)):
        q_est = _leaf(R.multiply(e, q))
        torch.stack(T.heading_inclination(q_est, t64(q))).sum().backward()
        assert torch.isfinite(q_est.grad).all()


Func = Callable[..., torch.Tensor]


@pytest.mark.parametrize(
    ("fn", "make"),
    [
        (T.multiply, lambda: (random_quats((3,)), random_quats((3,)))),
        (T.normalize, lambda: (RNG.normal(size=(3, 4)),)),
        (T.rotate, lambda: (random_quats((3,)), RNG.normal(size=(3, 3)))),
        (T.rotate_inverse, lambda: (random_quats((3,)), RNG.normal(size=(3, 3)))),
        (T.to_matrix, lambda: (RNG.normal(size=(3, 4)),)),
        (T.from_matrix, lambda: (R.to_matrix(random_quats((3,))),)),
        (T.from_rotvec, lambda: (RNG.normal(size=(3, 3)),)),
        (T.to_rotvec, lambda: (random_quats((3,)),)),
        (T.from_6d, lambda: (RNG.normal(size=(3, 6)),)),
        (T.to_6d, lambda: (random_quats((3,)),)),
        (T.heading, lambda: (random_quats((3,)),)),
    ],
)
def test_gradients_match_finite_differences(fn: Func, make: Callable[[], tuple[np.ndarray, ...]]) -> None:
    inputs = tuple(_leaf(x) for x in make())
    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-5)


def test_gradients_are_finite_at_singular_points() -> None:
    r = _leaf(np.zeros((2, 3)))
    T.from_rotvec(r).sum().backward()
    assert torch.isfinite(r.grad).all()
    q = _leaf(np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0]]))
    T.to_rotvec(q).sum().backward()
    assert torch.isfinite(q.grad).all()
    z = _leaf(np.zeros((2, 4)))
    out = T.normalize(z)
    assert_close(out, np.zeros((2, 4)))
    out.sum().backward()
    assert torch.isfinite(z.grad).all()
    d6 = _leaf(np.array([[1.0, 0, 0, 2.0, 0, 0]]))  # parallel halves: degenerate but finite
    T.matrix_from_6d(d6).sum().backward()
    assert torch.isfinite(d6.grad).all()
    assert torch.autograd.gradcheck(T.from_rotvec, (_leaf(np.array([[1e-8, -2e-8, 3e-9]])),), eps=1e-10, atol=1e-5)


# --- dtypes, shapes, no in-place, errors ------------------------------------------------------------------


def test_float32_works_and_keeps_dtype() -> None:
    q, p = quats_batch(), quats_batch()[::-1]
    q32 = torch.as_tensor(np.ascontiguousarray(q), dtype=torch.float32)
    p32 = torch.as_tensor(np.ascontiguousarray(p), dtype=torch.float32)
    v32 = torch.ones(3, dtype=torch.float32)
    outs = {
        "multiply": (T.multiply(q32, p32), R.multiply(q, p)),
        "rotate": (T.rotate(q32, v32), R.rotate(q, np.ones(3))),
        "to_matrix": (T.to_matrix(q32), R.to_matrix(q)),
        "to_6d": (T.to_6d(q32), T.to_6d(t64(q)).numpy()),
        "qad": (T.qad(q32, p32), M.qad(q, p)),
        "rel_qad": (T.rel_qad(q32, p32), M.rel_qad(q, p)),
        "heading": (T.heading(q32), R.heading(q)),
    }
    for name, (mine, ref) in outs.items():
        assert mine.dtype == torch.float32, name
        np.testing.assert_allclose(mine.numpy(), ref, atol=2e-3 if name == "heading" else 1e-5, err_msg=name)
    # float32 gradient of qad at zero error is finite too.
    a = q32.clone().requires_grad_(True)
    T.qad(a, q32).sum().backward()
    assert torch.isfinite(a.grad).all()


def test_inputs_are_not_modified() -> None:
    q, p = _leaf(quats_batch()), _leaf(-quats_batch())  # leaves requiring grad reject in-place edits anyway
    v = _leaf(RNG.normal(size=(6, 50, 3)))
    before = [x.detach().clone() for x in (q, p, v)]
    outs = [
        T.multiply(q, p),
        T.conjugate(q),
        T.normalize(q),
        T.canonical(p),
        T.rotate(q, v),
        T.rotate_inverse(q, v),
        T.to_matrix(q),
        T.from_matrix(T.to_matrix(q)),
        T.to_rotvec(p),
        T.from_rotvec(v),
        T.to_6d(q),
        T.qad(q, p),
        T.rel_qad(q, p),
        *T.heading_inclination(q, p),
        T.heading(q),
    ]
    sum(o.sum() for o in outs).backward()
    for x, b in zip((q, p, v), before, strict=True):
        assert torch.equal(x.detach(), b)


def test_any_leading_shape() -> None:
    for shape in [(), (5,), (2, 3), (2, 1, 4)]:
        q = t64(random_quats(shape))
        assert T.multiply(q, q).shape == (*shape, 4)
        assert T.to_matrix(q).shape == (*shape, 3, 3)
        assert T.from_matrix(T.to_matrix(q)).shape == (*shape, 4)
        assert T.to_rotvec(q).shape == (*shape, 3)
        assert T.from_rotvec(T.to_rotvec(q)).shape == (*shape, 4)
        assert T.to_6d(q).shape == (*shape, 6)
        assert T.from_6d(T.to_6d(q)).shape == (*shape, 4)
        assert T.qad(q, q).shape == shape
        assert T.heading(q).shape == shape
    assert T.rotate(t64(random_quats((4, 1))), torch.ones(3, 3, dtype=torch.float64)).shape == (4, 3, 3)


def test_normalize_strict_names_the_bad_index() -> None:
    q = t64(random_quats((3, 2)))
    q[2, 1] = 0.0
    with pytest.raises(ValueError, match=r"\(2, 1\)"):
        T.normalize_strict(q)
    q[2, 1] = float("nan")
    with pytest.raises(ValueError, match=r"\(2, 1\)"):
        T.normalize_strict(q)
    assert torch.isfinite(T.normalize(q[:2])).all()


@pytest.mark.parametrize(
    "call",
    [
        lambda: T.multiply(torch.ones(3), torch.ones(4)),
        lambda: T.conjugate(torch.ones(2, 3)),
        lambda: T.normalize(torch.ones(5)),
        lambda: T.rotate(torch.ones(4), torch.ones(4)),
        lambda: T.to_matrix(torch.ones(3, 3)),
        lambda: T.from_matrix(torch.ones(3, 4)),
        lambda: T.from_rotvec(torch.ones(4)),
        lambda: T.to_rotvec(torch.ones(3)),
        lambda: T.from_6d(torch.ones(5)),
        lambda: T.matrix_to_6d(torch.ones(3)),
        lambda: T.qad(torch.ones(3), torch.ones(3)),
    ],
)
def test_wrong_trailing_shape_raises_value_error(call: Callable[[], object]) -> None:
    with pytest.raises(ValueError):
        call()
