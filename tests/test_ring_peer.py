"""The RING peer adapter against a fake ``ring`` module: graphs, units, conventions, world assembly, errors."""

from __future__ import annotations

import importlib.metadata
import sys
import types
from typing import Any

import numpy as np
import pytest

from baselines import peers
from imubench import rotations as rot
from imubench.estimators import TrialSpec, list_estimators, load_plugins
from imubench.scoring import joint_errors, joints_of


def _mtw() -> Any:
    from imubench.data.segments import MTWAWINDA

    return MTWAWINDA


class FakeNet:
    """Stands in for a RING filter: records its inputs; outputs fixed per-node quaternions in RING's conventions
    (root: earth -> body, i.e. the inverse of segment -> world; child: body -> parent)."""

    def __init__(self, lam: list[int], ts: float, out: np.ndarray, **kw: Any) -> None:
        self.lam, self.ts, self.kw, self.out, self.calls = lam, ts, kw, out, []

    def apply(self, X: np.ndarray, params: Any = None, state: Any = None, y: Any = None, lam: Any = None) -> Any:
        self.calls.append((np.array(X), state))
        b, t, n, _ = X.shape
        steps = 0 if state is None else state
        return np.broadcast_to(self.out[:, None], (b, t, n, 4)).copy(), steps + t


@pytest.fixture
def fake_ring(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """A ``ring`` module whose ``RING(lam, Ts, **kw)`` returns a :class:`FakeNet` with ``box['out']``."""
    box: dict[str, Any] = {}

    def make(lam: list[int], ts: float, **kw: Any) -> FakeNet:
        out = box["out_fn"](lam, ts)
        box["net"] = FakeNet(lam, ts, out, **kw)
        return box["net"]

    mod = types.ModuleType("ring")
    mod.RING = make  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ring", mod)
    return box


def _truth(sset: Any, seed: int = 0) -> np.ndarray:
    """Random segment -> NWU orientations, (S, 4), root heading 0."""
    rng = np.random.default_rng(seed)
    q = rot.normalize(rng.normal(size=(sset.n, 4)))
    return q


def _ring_outputs(q: np.ndarray, parents: tuple[int, ...], lam: tuple[int, ...], idx: np.ndarray) -> np.ndarray:
    """What a perfect RING would output for the graphs ``idx`` (B, N) under its conventions."""
    out = np.empty((*idx.shape, 4))
    for b, row in enumerate(idx):
        for n, seg in enumerate(row):
            p = parents[seg]
            out[b, n] = rot.conjugate(q[seg]) if lam[n] < 0 else rot.multiply(rot.conjugate(q[p]), q[seg])
    return out


@pytest.mark.parametrize("chains", ["pairs", "tree"])
def test_perfect_ring_gives_exact_joints_and_heading_free_root(fake_ring: dict[str, Any], chains: str) -> None:
    sset = _mtw()
    q = _truth(sset)
    fake_ring["out_fn"] = lambda lam, ts: _ring_outputs(q, sset.parents, *peers.ring_groups(sset.parents, chains))
    est = peers.RINGPeer(chains=chains, jit=False)
    est.reset(TrialSpec(segments=sset.segments, fs=60.0))
    net = fake_ring["net"]
    assert net.ts == pytest.approx(1 / 60) and net.kw["jit"] is False
    assert net.kw["use_lpf"] is False  # causal: no zero-phase filter
    t = 5
    acc = np.tile([0.0, 0.0, 1.0], (t, sset.n, 1))
    gyr = np.full((t, sset.n, 3), 0.1)
    got = est.estimate(acc, gyr, None, 1 / 60)
    assert got.shape == (t, sset.n, 4)
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), 1.0, atol=1e-9)
    joints = joints_of(sset.segments)
    err = joint_errors(got, np.broadcast_to(q, got.shape), joints)
    assert err.max() < 1e-4  # relative orientations fed back exactly
    # Root: the inclination of the truth, heading 0 (rotation about world z removed).
    root = got[0, 0]
    assert root[3] == pytest.approx(0.0, abs=1e-9)  # no twist about world z (swing-twist)
    up_true = rot.rotate_inverse(q[0], np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(rot.rotate_inverse(root, np.array([0.0, 0.0, 1.0])), up_true, atol=1e-9)
    # One common heading separates the whole estimate from the truth.
    d = rot.multiply(got[0], rot.conjugate(q))
    np.testing.assert_allclose(np.abs(np.einsum("sk,k->s", d, d[0])), 1.0, atol=1e-9)


def test_inputs_units_graphs_and_streaming_state(fake_ring: dict[str, Any]) -> None:
    sset = _mtw()
    lam, idx = peers.ring_groups(sset.parents, "pairs")
    assert lam == (-1, 0) and idx.shape == (len(joints_of(sset.segments)), 2)
    assert [tuple(r) for r in idx] == joints_of(sset.segments)  # one two-body chain per joint, parent first
    fake_ring["out_fn"] = lambda lam, ts: np.tile([1.0, 0, 0, 0], (len(idx), 2, 1))
    est = peers.RINGPeer(jit=False)
    est.reset(TrialSpec(segments=sset.segments, fs=100.0))
    acc = np.arange(sset.n * 3, dtype=float).reshape(sset.n, 3)
    gyr = -acc
    out = est.step(acc, gyr, None, 0.01)
    assert out.shape == (sset.n, 4)
    X, state = fake_ring["net"].calls[0]
    assert X.shape == (len(idx), 1, 2, 9) and X.dtype == np.float32 and state is None
    np.testing.assert_allclose(X[3, 0, 1, :3], acc[idx[3, 1]] * peers.G0, rtol=1e-6)  # g -> m/s²
    np.testing.assert_allclose(X[3, 0, 0, 3:6], gyr[idx[3, 0]], rtol=1e-6)  # rad/s as given
    assert not X[..., 6:].any()  # joint axes unknown
    est.step(acc, gyr, None, 0.01)
    assert fake_ring["net"].calls[1][1] == 1  # the hidden state is carried from step to step
    est.reset(TrialSpec(segments=sset.segments, fs=100.0))
    est.step(acc, gyr, None, 0.01)
    assert fake_ring["net"].calls[0][1] is None  # reset starts fresh


def test_single_segment_and_unknown_sets(fake_ring: dict[str, Any]) -> None:
    fake_ring["out_fn"] = lambda lam, ts: np.array([[rot.conjugate(rot.from_axis_angle([1.0, 0, 0], 0.5))]])
    est = peers.RINGPeer(jit=False)
    est.reset(TrialSpec(segments=("imu",), fs=60.0))
    q = est.step(np.zeros((1, 3)), np.zeros((1, 3)), None, 1 / 60)
    np.testing.assert_allclose(q[0], rot.from_axis_angle([1.0, 0, 0], 0.5), atol=1e-9)
    with pytest.raises(ValueError, match="kinematic tree"):
        est.reset(TrialSpec(segments=("a", "b"), fs=60.0))
    with pytest.raises(ValueError, match="chains"):
        peers.RINGPeer(chains="star")
    with pytest.raises(RuntimeError, match="reset"):
        peers.RINGPeer().step(np.zeros((1, 3)), np.zeros((1, 3)), None, 0.01)


def test_clear_error_without_the_package(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ring", None)  # import ring -> ImportError
    with pytest.raises(ImportError, match=r"imt-ring.*\[ring\]"):
        peers.RINGPeer().reset(TrialSpec(segments=("imu",), fs=60.0))
    other = types.ModuleType("ring")  # the unrelated cache package of the same import name
    monkeypatch.setitem(sys.modules, "ring", other)
    with pytest.raises(ImportError, match="not imt-ring"):
        peers.RINGPeer().reset(TrialSpec(segments=("imu",), fs=60.0))


def test_registered_only_when_installed() -> None:
    try:
        importlib.metadata.distribution("imt-ring")
        installed = True
    except importlib.metadata.PackageNotFoundError:
        installed = False
    load_plugins()
    assert peers.HAVE_RING is installed
    assert ("ring" in {i.name for i in list_estimators()}) is installed
