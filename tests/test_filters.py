"""Classical filters: step == estimate, convergence, NWU frame, TRIAD start, rejection, parameter checks."""

from __future__ import annotations

import numpy as np
import pytest

import baselines  # noqa: F401  (registers the filters)
from baselines.filters import CLASSICAL, madgwick
from baselines.filters.base import initial_orientation
from imubench import rotations as rot
from imubench.estimators import TrialSpec, make_estimator
from imubench.metrics import qad

FS = 100.0
FIELD = np.array([np.cos(np.radians(60)), 0.0, -np.sin(np.radians(60))])  # NWU, dip 60 deg


def _spec(s: int, use_mag: bool = True) -> TrialSpec:
    return TrialSpec(tuple(f"s{i}" for i in range(s)), FS, "test", use_mag)


def _motion(n: int, s: int, seed: int = 0, rate: float = 1.0) -> dict[str, np.ndarray]:
    """Noise-free MARG data from a known smooth rotation (NWU): truth q, acc g, gyr rad/s, mag unit."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    f = rng.uniform(0.1, 0.5, (s, 3))
    ph = rng.uniform(0, 2 * np.pi, (s, 3))
    gyr = rate * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None])
    q = np.empty((n, s, 4))
    q[0] = rot.normalize(rng.normal(size=(s, 4)))
    step = rot.from_rotvec(gyr / FS)
    for k in range(1, n):
        q[k] = rot.multiply(q[k - 1], step[k])
    acc = rot.rotate_inverse(q, np.array([0.0, 0.0, 1.0]))
    mag = rot.rotate_inverse(q, FIELD)
    return {"q": q, "acc": acc, "gyr": gyr, "mag": mag}


def _stream(est, d, spec, dt):
    est.reset(spec)
    return np.stack([est.step(d["acc"][k], d["gyr"][k], d["mag"][k], dt[k]) for k in range(len(dt))])


@pytest.mark.parametrize("name", CLASSICAL)
def test_step_equals_estimate_and_unit_norm(name: str) -> None:
    rng = np.random.default_rng(3)
    n, s = 200, 4
    d = {
        "acc": rng.normal(size=(n, s, 3)) * 0.3 + [0, 0, 1],
        "gyr": rng.normal(size=(n, s, 3)),
        "mag": rng.normal(size=(n, s, 3)) * 0.2 + FIELD,
    }
    dt = rng.uniform(0.005, 0.015, n)
    est = make_estimator(name)
    a = _stream(est, d, _spec(s), dt)
    est.reset(_spec(s))
    b = est.estimate(d["acc"], d["gyr"], d["mag"], dt)
    assert b.shape == (n, s, 4)
    np.testing.assert_allclose(a, b, atol=1e-6, rtol=0)
    np.testing.assert_allclose(np.linalg.norm(b, axis=-1), 1.0, atol=1e-12)
    # estimate continues from the current state: half by steps then the rest in one call is the same.
    est.reset(_spec(s))
    for k in range(50):
        est.step(d["acc"][k], d["gyr"][k], d["mag"][k], dt[k])
    c = est.estimate(d["acc"][50:], d["gyr"][50:], d["mag"][50:], dt[50:])
    np.testing.assert_allclose(c, b[50:], atol=1e-6, rtol=0)


@pytest.mark.parametrize("name", ["madgwick-marg", "madgwick-marg-reject", "mahony-marg", "ekf-marg",
                                  "complementary", "integral"])  # fmt: skip
def test_marg_filters_track_a_known_rotation_in_nwu(name: str) -> None:
    d = _motion(1500, 3)
    est = make_estimator(name)
    est.reset(_spec(3))
    q = est.estimate(d["acc"], d["gyr"], d["mag"], 1 / FS)
    # Absolute (not heading-aligned) error: the output world must be NWU with north on the field.
    err = qad(q[500:], d["q"][500:], degrees=True)
    assert float(np.max(err)) < 2.0, f"{name}: max error {np.max(err):.3f} deg"


@pytest.mark.parametrize("name", ["madgwick-imu", "mahony-imu", "ekf-imu"])
def test_imu_filters_track_inclination(name: str) -> None:
    from imubench.metrics import heading_inclination

    d = _motion(1500, 3, seed=1)
    est = make_estimator(name)
    est.reset(_spec(3))
    q = est.estimate(d["acc"], d["gyr"], d["mag"], 1 / FS)
    _, _, incl = heading_inclination(q[500:], d["q"][500:], degrees=True)
    assert float(np.max(incl)) < 2.0


def test_filters_recover_from_a_wrong_start() -> None:
    # Stationary segment: the start is wrong by 30 deg of heading; MARG filters must pull it back to north.
    n = 3000
    q_true = rot.from_euler_xyz(np.array([[0.3, -0.2, 1.0]]))
    acc = np.broadcast_to(rot.rotate_inverse(q_true, [0, 0, 1.0]), (n, 1, 3))
    mag = np.broadcast_to(rot.rotate_inverse(q_true, FIELD), (n, 1, 3))
    gyr = np.zeros((n, 1, 3))
    q0 = rot.multiply(rot.from_axis_angle([0, 0, 1.0], np.radians(30)), q_true)
    out = madgwick(acc, gyr, mag, 1 / FS, q0, beta=0.1)
    assert qad(out[0], q_true, degrees=True)[0] > 25
    # Madgwick's fixed-size gradient step leaves a limit cycle of about beta·dt (0.06 deg) at rest.
    assert qad(out[-1], q_true, degrees=True)[0] < 0.1


def test_initial_orientation_is_triad() -> None:
    q_true = rot.from_euler_xyz(np.array([[0.4, 0.1, -2.0], [-1.0, 0.5, 0.3]]))
    acc = rot.rotate_inverse(q_true, [0, 0, 1.0])
    mag = rot.rotate_inverse(q_true, FIELD)
    np.testing.assert_allclose(rot.canonical(initial_orientation(acc, mag, True)), rot.canonical(q_true), atol=1e-9)
    np.testing.assert_allclose(
        rot.canonical(initial_orientation(acc, mag, True)), rot.canonical(rot.from_acc_mag(acc, mag)), atol=1e-12
    )
    # At rest with consistent data, the first output of the correct filters is the TRIAD solution itself.
    # IMU-only filters use the field for their start only, so they start at TRIAD too.
    for name in ("madgwick-marg", "mahony-marg", "ekf-marg", "complementary", "integral",
                 "madgwick-imu", "mahony-imu", "ekf-imu"):  # fmt: skip
        est = make_estimator(name)
        est.reset(_spec(2))
        q = est.step(acc, np.zeros((2, 3)), mag, 1 / FS)
        assert np.max(qad(q, q_true, degrees=True)) < 1e-6, name
    # With the magnetometer switched off the start is tilt only (zero heading).
    est = make_estimator("madgwick-imu")
    est.reset(TrialSpec(segments=("a", "b"), fs=FS, use_magnetometer=False))
    q = est.step(acc, np.zeros((2, 3)), mag, 1 / FS)
    np.testing.assert_allclose(rot.canonical(q), rot.canonical(rot.from_acc(acc)), atol=1e-9)


def test_use_magnetometer_false_ignores_mag() -> None:
    d = _motion(300, 2, seed=4)
    est = make_estimator("madgwick-marg")
    est.reset(_spec(2, use_mag=False))
    a = est.estimate(d["acc"], d["gyr"], d["mag"], 1 / FS)
    est.reset(_spec(2, use_mag=False))
    b = est.estimate(d["acc"], d["gyr"], np.zeros_like(d["mag"]) + 5.0, 1 / FS)
    np.testing.assert_array_equal(a, b)


def test_broad_compat_differs_from_correct_madgwick() -> None:
    d = _motion(800, 2, seed=2)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    good = madgwick(d["acc"], d["gyr"], d["mag"], 1 / FS, q0, beta=0.12)
    quirk = madgwick(d["acc"], d["gyr"], d["mag"], 1 / FS, q0, beta=0.12, compat=True)
    assert np.max(qad(good, quirk, degrees=True)) > 0.5
    # At rest from a 30 deg heading error: the half-size reference field of the quirk weakens the
    # magnetometer term, so it recovers far more slowly than the correct filter.
    n = 1000
    q_true = rot.from_euler_xyz(np.array([[0.3, -0.2, 1.0]]))
    acc = np.broadcast_to(rot.rotate_inverse(q_true, [0, 0, 1.0]), (n, 1, 3))
    mag = np.broadcast_to(rot.rotate_inverse(q_true, FIELD), (n, 1, 3))
    start = rot.multiply(rot.from_axis_angle([0, 0, 1.0], np.radians(30)), q_true)
    fixed = madgwick(acc, np.zeros((n, 1, 3)), mag, 1 / FS, start, beta=0.05)
    buggy = madgwick(acc, np.zeros((n, 1, 3)), mag, 1 / FS, start, beta=0.05, compat=True)
    assert qad(fixed[-1], q_true, degrees=True)[0] < 0.1
    assert qad(buggy[-1], q_true, degrees=True)[0] > 1.0
    assert make_estimator("madgwick-marg", broad_compat=True).get_params()["broad_compat"] is True


def test_rejection_falls_back_to_imu_update_outside_band() -> None:
    d = _motion(400, 2, seed=5)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    bad = d["mag"] * 1.5  # field norm 1.5: outside (0.9, 1.1), every sample rejected
    rej = madgwick(d["acc"], d["gyr"], bad, 1 / FS, q0, beta=0.05, band=(0.9, 1.1))
    imu = madgwick(d["acc"], d["gyr"], bad, 1 / FS, q0, beta=0.05, use_mag=False)
    marg = madgwick(d["acc"], d["gyr"], bad, 1 / FS, q0, beta=0.05)
    np.testing.assert_array_equal(rej, imu)
    assert np.max(np.abs(rej - marg)) > 1e-4
    # Inside the band it is the plain MARG update.
    inside = madgwick(d["acc"], d["gyr"], d["mag"], 1 / FS, q0, beta=0.05, band=(0.9, 1.1))
    np.testing.assert_array_equal(inside, madgwick(d["acc"], d["gyr"], d["mag"], 1 / FS, q0, beta=0.05))


def test_missing_mag_is_an_imu_update() -> None:
    d = _motion(200, 1, seed=6)
    q0 = initial_orientation(d["acc"][0], d["mag"][0], True)
    nan = madgwick(d["acc"], d["gyr"], np.full_like(d["mag"], np.nan), 1 / FS, q0, beta=0.05)
    imu = madgwick(d["acc"], d["gyr"], d["mag"], 1 / FS, q0, beta=0.05, use_mag=False)
    np.testing.assert_array_equal(nan, imu)


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("madgwick-marg", {"beta": -0.1}, "beta"),
        ("madgwick-imu", {"beta": float("nan")}, "beta"),
        ("madgwick-marg-reject", {"band": (1.1, 0.9)}, "band"),
        ("madgwick-marg-reject", {"band": (1.0, 1.0)}, "band"),
        ("madgwick-marg-reject", {"band": 3}, "band"),
        ("mahony-marg", {"kp": -1}, "kp"),
        ("mahony-imu", {"ki": "x"}, "ki"),
        ("ekf-marg", {"acc_var": 0.0}, "acc_var"),
        ("ekf-imu", {"gyr_var": -1.0}, "gyr_var"),
        ("complementary", {"tau": 0}, "tau"),
    ],
)
def test_bad_parameters_raise_clear_errors(name: str, params: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_estimator(name, **params)


def test_bad_inputs_raise_clear_errors() -> None:
    est = make_estimator("madgwick-marg")
    with pytest.raises(RuntimeError, match="reset"):
        est.step(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.01)
    est.reset(_spec(2))
    with pytest.raises(ValueError, match="shape"):
        est.step(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), 0.01)
    with pytest.raises(ValueError, match="dt"):
        est.step(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), 0.0)
    with pytest.raises(ValueError, match="dt"):
        est.estimate(np.zeros((5, 2, 3)), np.zeros((5, 2, 3)), np.zeros((5, 2, 3)), np.ones(4))


def test_defaults_are_the_papers() -> None:
    assert make_estimator("madgwick-imu").beta == 0.033
    assert make_estimator("madgwick-marg").beta == 0.041
    assert make_estimator("madgwick-marg-reject").band == (0.90, 1.10)
    m = make_estimator("mahony-marg")
    assert (m.kp, m.ki, m.ahrs_compat) == (1.0, 0.3, False)
    p = make_estimator("mahony-imu-ahrs03")
    assert (p.kp, p.ki, p.ahrs_compat) == (1.0, 0.3, True)
    e = make_estimator("ekf-marg")
    assert (e.gyr_var, e.acc_var, e.mag_var) == pytest.approx((0.09, 0.25, 0.64))


@pytest.mark.parametrize("name", [*CLASSICAL, "vqf-9d", "vqf-6d"])
def test_check_estimator_passes(name: str) -> None:
    from imubench.estimators import estimator_info
    from imubench.estimators.checks import check_estimator

    try:
        estimator_info(name)
    except KeyError:
        pytest.skip(f"{name} is not registered (optional package missing)")
    report = check_estimator(name, max_samples=200)
    assert report.passed, str(report)


def test_vqf_adapter_outputs_nwu() -> None:
    pytest.importorskip("vqf")
    d = _motion(3000, 1, seed=7, rate=0.3)
    est = make_estimator("vqf-9d")
    est.reset(_spec(1))
    q = est.estimate(d["acc"], d["gyr"], d["mag"], 1 / FS)
    assert float(np.median(qad(q[2000:], d["q"][2000:], degrees=True))) < 3.0


def test_ekf_imu_does_not_diverge_on_body_motion() -> None:
    """Regression: with an uninformative prior the heading-blind EKF diverged within seconds of motion."""
    import imubench
    from imubench.estimators import run_trial

    ds = imubench.load_dataset("synth-mtwawinda", scale="small")
    tid = next(t for t in ds.split("test") if "random" in t)
    tr = ds.trial(tid)
    spec = TrialSpec(tr.segments, tr.fs, ds.name)
    args = (tr.acc.astype(float), tr.gyr.astype(float), tr.mag.astype(float), tr.dt(), spec)
    err = {name: float(np.nanmean(qad(run_trial(make_estimator(name), *args), tr.quat, degrees=True)))
           for name in ("ekf-imu", "madgwick-imu")}  # fmt: skip
    assert err["ekf-imu"] < 2.0 * err["madgwick-imu"] + 2.0, err
    # ahrs's prior (p0 = 1) is still available and is what diverges.
    diverged = float(np.nanmean(qad(run_trial(make_estimator("ekf-imu", p0=1.0), *args), tr.quat, degrees=True)))
    assert diverged > err["ekf-imu"]


def test_mahony_integral_removes_a_gyro_bias_that_ahrs03_mahony_keeps() -> None:
    # A sensor at rest, level, with a constant gyro bias about x. Mahony's integral term learns the bias and
    # the tilt error vanishes; ahrs 0.3's Mahony (integral not accumulated) is a proportional filter with gain
    # kp + ki, so it settles at a constant tilt error of bias / (kp + ki).
    n, bias = 6000, 0.01  # 60 s at 100 Hz, rad/s
    acc = np.broadcast_to([0.0, 0.0, 1.0], (n, 1, 3))
    gyr = np.broadcast_to([bias, 0.0, 0.0], (n, 1, 3))
    mag = np.broadcast_to(FIELD, (n, 1, 3))
    level = np.array([[1.0, 0.0, 0.0, 0.0]])
    spec = TrialSpec(("s0",), FS, "test", False)
    errs = {}
    for name in ("mahony-imu", "mahony-imu-ahrs03"):
        est = make_estimator(name)
        est.reset(spec)
        errs[name] = qad(est.estimate(acc, gyr, mag, 1 / FS)[-1], level)[0]  # rad
    assert errs["mahony-imu"] < 1e-4
    assert errs["mahony-imu-ahrs03"] == pytest.approx(bias / 1.3, rel=0.01)


def test_ahrs03_mahony_is_the_proportional_filter_with_summed_gains() -> None:
    d = _motion(800, 2, seed=3, rate=2.0)
    spec = _spec(2)
    out = {}
    for key, name, params in (
        ("paper", "mahony-imu-ahrs03", {}),
        ("flag", "mahony-imu", {"ahrs_compat": True}),
        ("gains", "mahony-imu", {"kp": 1.3, "ki": 0.0}),
        ("ecf", "mahony-imu", {}),
    ):
        est = make_estimator(name, **params)
        est.reset(spec)
        out[key] = est.estimate(d["acc"], d["gyr"], d["mag"], 1 / FS)
    np.testing.assert_array_equal(out["paper"], out["flag"])
    np.testing.assert_allclose(out["paper"], out["gains"], atol=1e-12)
    assert not np.allclose(out["paper"], out["ecf"])
    with pytest.raises(ValueError, match="at most one"):
        make_estimator("mahony-imu", ahrs_compat=True, broad_compat=True)
    assert make_estimator("mahony-marg", ahrs_compat="yes").ahrs_compat is True  # text read by the declared type
    with pytest.raises(ValueError, match="ahrs_compat"):
        make_estimator("mahony-marg", ahrs_compat="maybe")
