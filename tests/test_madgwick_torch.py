"""The torch twin of Madgwick's filter: equal to the numba kernel, batched, differentiable, state injection."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from baselines.filters.base import initial_orientation
from baselines.filters.madgwick import madgwick
from baselines.filters.madgwick_torch import madgwick_sequence, madgwick_step
from imubench import rotations as rot
from imubench.metrics import qad

FS = 100.0
FIELD = np.array([np.cos(np.radians(60)), 0.0, -np.sin(np.radians(60))])  # NWU, dip 60 deg
VARIANTS = {
    "marg": {"use_mag": True},
    "imu": {"use_mag": False},
    "marg-reject": {"use_mag": True, "band": (0.9, 1.1)},
    "marg-compat": {"use_mag": True, "compat": True},
}


def _noisy_motion(n: int, s: int, seed: int) -> dict[str, np.ndarray]:
    """MARG readings of a smooth random rotation with noise, a gyro bias, field disturbances and bad samples."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    f = rng.uniform(0.1, 0.8, (s, 3))
    ph = rng.uniform(0, 2 * np.pi, (s, 3))
    gyr = 2.0 * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None])
    q = np.empty((n, s, 4))
    q[0] = rot.normalize(rng.normal(size=(s, 4)))
    step = rot.from_rotvec(gyr / FS)
    for k in range(1, n):
        q[k] = rot.multiply(q[k - 1], step[k])
    acc = rot.rotate_inverse(q, np.array([0.0, 0.0, 1.0])) + 0.05 * rng.normal(size=(n, s, 3))
    mag = rot.rotate_inverse(q, FIELD) * rng.uniform(0.8, 1.2, (n, s, 1))  # norms in and out of the band
    gyr = gyr + 0.02 + 0.01 * rng.normal(size=(n, s, 3))
    # The kernel's special cases: a NaN gyro, a zero and a NaN acc, a NaN mag, an all-zero mag.
    gyr[5, 0] = np.nan
    acc[7, 0] = 0.0
    acc[8, -1, 1] = np.nan
    mag[9, 0] = np.nan
    mag[11, -1] = 0.0
    return {"acc": acc, "gyr": gyr, "mag": mag, "dt": np.full(n, 1 / FS) * rng.uniform(0.9, 1.1, n)}


def _twin(d: dict[str, np.ndarray], q0: np.ndarray, beta: float, **kw: object) -> np.ndarray:
    with torch.no_grad():
        out = madgwick_sequence(*(torch.from_numpy(d[k]) for k in ("acc", "gyr", "mag", "dt")),
                                torch.from_numpy(q0), beta, **kw)  # fmt: skip
    return out.numpy()


@pytest.mark.parametrize("variant", VARIANTS)
def test_twin_equals_numba_kernel_in_float64(variant: str) -> None:
    d = _noisy_motion(600, 3, seed=1)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    kw = VARIANTS[variant]
    ref = madgwick(d["acc"], d["gyr"], d["mag"], d["dt"], q0, beta=0.1, **kw)  # type: ignore[arg-type]
    out = _twin(d, q0, 0.1, **kw)
    assert np.max(qad(out, ref)) < 1e-9


def test_twin_equals_numba_on_a_simulated_trial() -> None:
    import imubench

    ds = imubench.load_dataset("synth-ergowear", scale="small")
    tr = ds.trial(ds.split("test")[0])
    n = min(len(tr.acc), 1200)  # 20 s of a test trial keep the test fast
    d = {k: np.asarray(getattr(tr, k)[:n], np.float64) for k in ("acc", "gyr", "mag")} | {"dt": tr.dt()[:n]}
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    for kw in ({"use_mag": True}, {"use_mag": False}, {"use_mag": True, "band": (0.9, 1.1)}):
        ref = madgwick(d["acc"], d["gyr"], d["mag"], d["dt"], q0, beta=0.041, **kw)  # type: ignore[arg-type]
        assert np.max(qad(_twin(d, q0, 0.041, **kw), ref)) < 1e-9, kw


def test_batch_axes_are_independent_filters_with_their_own_dt_and_gain() -> None:
    """(B, T, S) with per-sequence dt and a per-(sequence, segment) beta equals B separate numba runs."""
    runs = [_noisy_motion(300, 2, seed=s) for s in (2, 3, 4)]
    q0 = np.stack([initial_orientation(r["acc"][0], r["mag"][0], True) for r in runs])
    beta = np.array([[0.02, 0.3], [0.1, 0.1], [0.5, 0.05]])
    stacked = {k: torch.from_numpy(np.stack([r[k] for r in runs])) for k in ("acc", "gyr", "mag", "dt")}
    with torch.no_grad():
        out = madgwick_sequence(stacked["acc"], stacked["gyr"], stacked["mag"], stacked["dt"],
                                torch.from_numpy(q0), torch.from_numpy(beta)).numpy()  # fmt: skip
    assert out.shape == (3, 300, 2, 4)
    for b, r in enumerate(runs):
        for s in range(2):
            ref = madgwick(r["acc"][:, s : s + 1], r["gyr"][:, s : s + 1], r["mag"][:, s : s + 1], r["dt"],
                           q0[b, s : s + 1], beta=float(beta[b, s]))  # fmt: skip
            assert np.max(qad(out[b, :, s : s + 1], ref)) < 1e-9


def test_gradients_are_exact_and_reach_inputs_gain_and_state() -> None:
    d = _noisy_motion(12, 2, seed=5)
    # Finite differences need finite, usable readings (a zero vector jumps to usable when perturbed); the
    # masked samples are tested below.
    d["gyr"][5, 0] = 0.3
    d["acc"][7, 0] = d["acc"][6, 0]
    d["acc"][8, -1, 1] = 0.1
    d["mag"][9, 0] = d["mag"][8, 0]
    d["mag"][11, -1] = d["mag"][10, -1]
    # Start away from the first sample's TRIAD pose: at zero residual the normalised gradient direction
    # ∇f/|∇f| is discontinuous (the kernel's floor), where no finite difference is meaningful.
    start = rot.multiply(initial_orientation(d["acc"][0], d["mag"][0], True), rot.from_rotvec(np.full(3, 0.2)))
    q0 = torch.from_numpy(start).requires_grad_()
    acc, gyr, mag = (torch.from_numpy(d[k]).requires_grad_() for k in ("acc", "gyr", "mag"))
    beta = torch.tensor([0.2, 0.4], dtype=torch.float64, requires_grad=True)

    def run(acc: torch.Tensor, gyr: torch.Tensor, mag: torch.Tensor, q0: torch.Tensor, beta: torch.Tensor):
        return madgwick_sequence(acc, gyr, mag, 1 / FS, q0, beta, band=(0.85, 1.15))

    assert torch.autograd.gradcheck(run, (acc, gyr, mag, q0, beta), fast_mode=True)
    out = run(acc, gyr, mag, q0, beta)
    out[-1].sum().backward()
    for name, t in {"acc": acc, "gyr": gyr, "mag": mag, "q0": q0, "beta": beta}.items():
        assert t.grad is not None and torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0, name
    # Every step's inputs influence the last output: the gradient reaches the first sample.
    assert gyr.grad[0].abs().sum() > 0 and acc.grad[1].abs().sum() > 0


def test_masked_samples_give_finite_zero_gradients() -> None:
    """NaN/zero readings take the kernel's fallback branches; their (unused) inputs get a zero gradient, not NaN."""
    d = _noisy_motion(20, 2, seed=6)
    d["mag"][3, 1] = np.array([0.0, 0.0, 0.0])
    acc, gyr, mag = (torch.from_numpy(d[k]).requires_grad_() for k in ("acc", "gyr", "mag"))
    q0 = torch.from_numpy(initial_orientation(d["acc"][0], d["mag"][0], True))
    beta = torch.tensor(0.1, dtype=torch.float64, requires_grad=True)
    madgwick_sequence(acc, gyr, mag, 1 / FS, q0, beta, band=(0.9, 1.1))[-1].sum().backward()
    for t in (acc, gyr, mag, beta):
        assert torch.isfinite(t.grad).all()
    assert torch.all(gyr.grad[5, 0] == 0) and torch.all(acc.grad[7, 0] == 0) and torch.all(mag.grad[3, 1] == 0)
    # An out-of-band field sample is rejected: no gradient reaches it.
    norms = np.linalg.norm(d["mag"], axis=-1)
    out_of_band = np.argwhere((norms < 0.9) | (norms > 1.1))
    assert len(out_of_band) > 0
    assert all(torch.all(mag.grad[t, s] == 0) for t, s in out_of_band)


def test_hook_injects_the_state_and_gradients_flow_through_it() -> None:
    d = _noisy_motion(200, 2, seed=7)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    injected = torch.from_numpy(rot.normalize(np.array([[0.5, 0.5, -0.5, 0.5], [0.0, 1.0, 0.0, 0.0]])))
    delta = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    k = 99

    def hook(t: int, q: torch.Tensor) -> torch.Tensor:
        if t != k:
            return q
        from imubench.rotations_torch import from_rotvec, multiply

        return multiply(injected, from_rotvec(delta))

    ins = [torch.from_numpy(d[key]) for key in ("acc", "gyr", "mag", "dt")]
    out = madgwick_sequence(*ins, torch.from_numpy(q0), 0.1, hook=hook)
    plain = _twin(d, q0, 0.1)
    np.testing.assert_array_equal(out[:k].detach().numpy(), plain[:k])
    np.testing.assert_allclose(out[k].detach().numpy(), injected.numpy(), atol=1e-15)
    # After the injection the filter runs on from the injected state, as the numba kernel started there.
    ref = madgwick(d["acc"][k + 1 :], d["gyr"][k + 1 :], d["mag"][k + 1 :], d["dt"][k + 1 :], injected.numpy(),
                   beta=0.1)  # fmt: skip
    assert np.max(qad(out[k + 1 :].detach().numpy(), ref)) < 1e-9
    out[-1].sum().backward()
    assert delta.grad is not None and delta.grad.abs().sum() > 0


def test_step_is_one_sequence_step() -> None:
    d = _noisy_motion(12, 2, seed=8)
    q0 = torch.from_numpy(initial_orientation(d["acc"][0], d["mag"][0], True))
    ins = [torch.from_numpy(d[key][:1]) for key in ("acc", "gyr", "mag")]
    seq = madgwick_sequence(*ins, float(d["dt"][0]), q0, 0.2)[0]
    one = madgwick_step(q0, ins[0][0], ins[1][0], ins[2][0], float(d["dt"][0]), 0.2)
    torch.testing.assert_close(seq, one, rtol=0, atol=0)


def test_float32_tracks_float64() -> None:
    d = _noisy_motion(500, 3, seed=9)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    with torch.no_grad():
        ins = [torch.from_numpy(d[k]).float() for k in ("acc", "gyr", "mag", "dt")]
        out32 = madgwick_sequence(*ins, torch.from_numpy(q0).float(), 0.1)
    assert out32.dtype == torch.float32
    # Round-off accumulates through the integration (heading is a random walk); a fraction of a degree.
    assert np.max(qad(out32.double().numpy(), _twin(d, q0, 0.1))) < 1e-2


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_twin_runs_on_the_gpu() -> None:
    d = _noisy_motion(300, 3, seed=10)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    with torch.no_grad():
        ins = [torch.from_numpy(d[k]).cuda() for k in ("acc", "gyr", "mag", "dt")]
        out = madgwick_sequence(*ins, torch.from_numpy(q0).cuda(), torch.tensor(0.1).cuda(), band=(0.9, 1.1))
    assert out.device.type == "cuda"
    assert np.max(qad(out.cpu().numpy(), _twin(d, q0, 0.1, band=(0.9, 1.1)))) < 1e-9


def test_bad_shapes_raise_clear_errors() -> None:
    z = torch.zeros(5, 2, 3, dtype=torch.float64)
    q0 = torch.zeros(2, 4, dtype=torch.float64)
    with pytest.raises(ValueError, match="q0 must have shape"):
        madgwick_sequence(z, z, z, 0.01, torch.zeros(3, 4, dtype=torch.float64), 0.1)
    with pytest.raises(ValueError, match="same shape"):
        madgwick_sequence(z, z[:4], z, 0.01, q0, 0.1)
    with pytest.raises(ValueError, match="dt must be"):
        madgwick_sequence(z, z, z, torch.ones(4), q0, 0.1)
    with pytest.raises(ValueError, match=r"\(\.\.\., T, S, 3\)"):
        madgwick_sequence(z[0], z[0], z[0], 0.01, q0, 0.1)
