"""Physics of the simulated sensors, on the noise-free path: readings come from the kinematics."""

import numpy as np
import pytest

from imubench import rotations as rot
from imubench.data.synth.body import SKELETONS, Body, forward_kinematics, npose_channels
from imubench.data.synth.field import MU0_4PI_UT, FieldProfile, MagneticField, earth_field
from imubench.data.synth.motion import Motion, Style, generate_motion
from imubench.data.synth.sensors import (
    G,
    SensorMotion,
    ideal_readings,
    mount_positions,
    nominal_mounting,
    sensor_poses,
)


def _setup(family: str, sequence: str, duration: float, seed: int = 3):
    model = SKELETONS[family]
    body = Body(model, 1.78)
    rng = np.random.default_rng(seed)
    style = Style.draw(rng, len(model.channel_names()))
    motion = generate_motion(body, sequence, duration, rng, style, (0.3, -0.2), 40.0)
    sm = SensorMotion.rigid(nominal_mounting(model.segments), mount_positions(body))
    return body, motion, sm


@pytest.fixture(scope="module")
def random_trial():
    body, motion, sm = _setup("mtwawinda", "random", 60.0)
    fieldm = MagneticField(earth_field(FieldProfile()), np.array([[1.0, 0.5, 1.0]]), np.array([[0.0, 5.0, 2.0]]))
    t = np.arange(int(60.0 * 60)) / 60.0 + 5.0
    return body, motion, sm, fieldm, t, ideal_readings(body, motion, sm, fieldm, t)


def test_gyro_integrates_to_the_reference_within_half_a_degree_over_60s(random_trial):
    *_, t, r = random_trial
    q = r.q_sens[0].copy()
    worst = 0.0
    dt = np.diff(t)
    for k in range(1, t.size):
        q = rot.normalize(rot.multiply(q, rot.from_rotvec(r.gyr[k] * dt[k - 1])))
        if k % 60 == 0:
            err = 2 * np.arccos(np.clip(np.abs(np.sum(q * r.q_sens[k], -1)), 0, 1))
            worst = max(worst, float(np.degrees(err).max()))
    assert worst < 0.5
    # The motion is genuinely dynamic (a trivial signal would pass the check above too).
    assert np.abs(r.gyr).max() > 2.0


def test_accelerometer_is_the_finite_difference_specific_force(random_trial):
    body, motion, sm, _, t, r = random_trial
    h = 5e-4  # a different step than the simulator's (2e-4 s)
    _, _, _, p_m = sensor_poses(body, motion, sm, t - h)
    _, _, _, p_p = sensor_poses(body, motion, sm, t + h)
    f_world = (p_p - 2 * r.p_sens + p_m) / h**2 + G * np.array([0, 0, 1.0])
    f = rot.rotate_inverse(r.q_sens, f_world)
    rel = np.linalg.norm(r.acc - f, axis=-1) / np.linalg.norm(f, axis=-1)
    assert rel.max() < 0.01
    assert np.abs(np.linalg.norm(r.acc, axis=-1) - G).max() > 3.0  # dynamic, not just gravity


def test_static_sensor_reads_one_g_up():
    model = SKELETONS["ergowear"]
    body = Body(model, 1.65)
    knots = np.repeat(npose_channels(model)[None], 40, axis=0)
    motion = Motion(knots=knots, spacing=0.05, duration=1.9)
    sm = SensorMotion.rigid(rot.identity((9,)), mount_positions(body))
    r = ideal_readings(
        body,
        motion,
        sm,
        MagneticField(earth_field(FieldProfile()), np.zeros((0, 3)), np.zeros((0, 3))),
        np.arange(100) / 100.0,
    )
    assert np.allclose(r.acc[:, 0], [0.0, 0.0, G], atol=1e-6)  # pelvis sensor, z up
    assert np.allclose(np.linalg.norm(r.acc, axis=-1), G, atol=1e-6)
    assert np.abs(r.gyr).max() < 1e-9


def test_magnetometer_is_the_field_at_the_sensor_in_the_sensor_frame(random_trial):
    *_, fieldm, _, r = random_trial
    expected = rot.rotate_inverse(r.q_sens, fieldm.at(r.p_sens))
    assert np.allclose(r.mag, expected, atol=1e-9)
    # The field model itself: on the axis of a dipole B = 2·(µ0/4π)·m / r³ (plus Earth).
    m = np.array([[0.0, 0.0, 3.0]])
    dip = MagneticField(np.zeros(3), np.zeros((1, 3)), m, radius=0.0)
    assert np.allclose(dip.at(np.array([0.0, 0.0, 0.5])), [0, 0, 2 * MU0_4PI_UT * 3.0 / 0.125])
    # A sensor moving through the dipole's neighbourhood sees a non-uniform field.
    assert np.ptp(np.linalg.norm(r.mag, axis=-1)) > 0.5


def test_reference_is_identity_in_tpose_and_unit_everywhere(random_trial):
    model = SKELETONS["mtwawinda"]
    body = Body(model, 1.71)
    c = npose_channels(model)[None]
    c[:, 6:] = 0.0
    q, _ = forward_kinematics(body, c)
    assert np.allclose(q, rot.identity((1, 17)))
    _, motion, *_ = random_trial
    q, p = forward_kinematics(body, motion.channels(np.linspace(0, 60, 500)))
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    # Bones keep their length: the forearm origin stays one upper-arm length from the upper arm's.
    i, j = model.segments.index("right_upper_arm"), model.segments.index("right_forearm")
    assert np.allclose(np.linalg.norm(p[:, j] - p[:, i], axis=-1), 0.35 * body.scale)


def test_ergowear_calibration_spot_is_cleaner_than_the_room():
    from imubench.data.synth.field import disturbance_ut, room_field
    from imubench.data.synth.profiles import MPU9250_GARMENT
    from imubench.data.synth.simulate import calibration_spot

    fp = MPU9250_GARMENT.field
    room = room_field(fp, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    spots = [calibration_spot(fp, room, rng) for _ in range(30)]
    anywhere = rng.uniform(-0.4, 0.4, (200, 2)) * fp.extent_m
    d_spot = np.median([disturbance_ut(room, s) for s in spots])
    d_room = np.median([disturbance_ut(room, (x, y)) for x, y in anywhere])
    # Subjects calibrate in an open area: the field there deviates from Earth's much less than elsewhere.
    assert d_spot < 0.6 * d_room
    assert d_room > 1.0  # µT: the rest of the lab is genuinely disturbed


def test_walkers_slow_down_and_turn_at_human_rates():
    from imubench.data.synth.body import ROOT_CHANNELS
    from imubench.data.synth.motion import KNOT_RATE

    body, motion, _ = _setup("mtwawinda", "circuit", 120.0, seed=5)
    k = motion.knots
    h = ROOT_CHANNELS.index("root.heading")
    win = int(KNOT_RATE * 1.2)  # about one stride: removes the pelvis' gait rotation
    box = np.ones(win) / win
    rate = np.convolve(np.gradient(k[:, h]) * KNOT_RATE, box, mode="same")  # deg/s
    v = np.convolve(np.linalg.norm(np.gradient(k[:, :2], axis=0), axis=1) * KNOT_RATE, box, mode="same")  # m/s
    turning = np.abs(rate) > 40.0
    assert turning.sum() > 0 and (np.abs(rate) < 5.0).sum() > 0  # the circuit has turns and straights
    assert np.abs(rate).max() < 110.0  # peak turn rate of human walking turns
    assert np.median(v[turning]) < 0.8 < np.median(v[np.abs(rate) < 5.0])  # slow in turns, ~1.2 m/s walking


def _frontal_tilt_deg(body, q, seg):
    """Frontal-plane (sideways) tilt of a segment's long axis in the world, about the walking direction."""
    i = body.model.segments.index(seg)
    axis = rot.rotate(q[:, i], np.broadcast_to(body.bones[i] / np.linalg.norm(body.bones[i]), q.shape[:1] + (3,)))
    fwd = rot.rotate(q[:, 0], np.broadcast_to([1.0, 0.0, 0.0], q.shape[:1] + (3,)))[:, :2]
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], -1)
    return np.degrees(np.arcsin(np.clip((axis[:, :2] * left).sum(1), -1.0, 1.0)))


def test_walking_legs_stay_plumb_and_give_no_dc_error_along_their_vertical():
    # Issue 8 follow-up (Mahony IMU heading drift): the hips ab/adduct against the pelvic obliquity, so the legs
    # do not roll sideways with the pelvis in step with their sagittal swing. That correlation gave each
    # shank's specific force a DC error along its mean vertical (8.5 mrad here before the fix), which Mahony's
    # integral term ramps into a heading drift of ki·d·t (°/s growing through the trial).
    body, motion, sm = _setup("mtwawinda", "circuit", 40.0, seed=3)
    fieldm = MagneticField(earth_field(FieldProfile()), np.zeros((0, 3)), np.zeros((0, 3)))
    t = np.arange(8 * 60, 45 * 60) / 60.0
    r = ideal_readings(body, motion, sm, fieldm, t)
    box = np.ones(60) / 60
    for seg in ("right_upper_leg", "left_upper_leg"):
        tilt = _frontal_tilt_deg(body, r.q_seg, seg)
        assert np.std(tilt - np.convolve(tilt, box, mode="same")) < 1.0, seg  # 1.6° when the legs rolled along
    a = r.acc / np.linalg.norm(r.acc, axis=-1, keepdims=True)
    v = rot.rotate_inverse(r.q_sens, np.broadcast_to([0.0, 0.0, 1.0], a.shape))
    d = (np.cross(a, v).mean(0) * v.mean(0)).sum(-1)
    segs = body.model.segments
    for seg in ("right_lower_leg", "left_lower_leg", "right_foot", "left_foot"):
        assert abs(d[segs.index(seg)]) < 4e-3, (seg, d[segs.index(seg)])


@pytest.mark.parametrize("seed", [3, 4])
def test_random_trial_subject_stands_in_place_with_a_foot_on_the_floor(seed):
    # Random trials are free movement while standing in place: the pelvis sways over the feet and at least one
    # foot is planted at any time (flat, at floor height, not sliding). Before generator 1.5.0 the pelvis glided
    # ±0.4 m and both legs swung freely at standing height (both ankles > 5 cm up ~60 % of the time, the lower
    # ankle sliding ~46 cm std, feet tilted ~26°); the free leg swing gave the shanks a chance DC specific-force
    # error along their vertical of up to ±9 mrad (Mahony heading drift).
    body, motion, sm = _setup("mtwawinda", "random", 60.0, seed=seed)
    t = np.arange(7.0, motion.duration, 0.05)
    q, p = forward_kinematics(body, motion.channels(t))
    q0, p0 = forward_kinematics(body, motion.channels(np.array([0.0])))
    segs = body.model.segments
    ia, ib = segs.index("right_foot"), segs.index("left_foot")
    za, zb = p[:, ia, 2] - p0[0, ia, 2], p[:, ib, 2] - p0[0, ib, 2]
    low = np.minimum(za, zb)
    assert np.mean(low > 0.05) < 0.01 and np.percentile(np.abs(low), 95) < 0.05  # a foot stays on the floor
    assert max(za.max(), zb.max()) > 0.2  # ... while the other leg is lifted now and then
    lower = np.where((za < zb)[:, None], p[:, ia, :2], p[:, ib, :2])
    assert lower.std(0).max() < 0.15  # the stance ankle does not slide around (0.46 m before)
    assert p[:, 0, :2].std(0).max() < 0.10  # the pelvis sways over the feet (0.41 m before)
    up = rot.rotate(q[:, [ia, ib]], np.broadcast_to([0.0, 0.0, 1.0], (t.size, 2, 3)))[..., 2]
    tilt = np.degrees(np.arccos(np.clip(np.where(za < zb, up[:, 0], up[:, 1]), -1.0, 1.0)))
    assert np.median(tilt) < 10.0  # the stance foot is about flat (26° before)
