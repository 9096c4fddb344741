"""Coordination of the simulated gait: frontal-plane sway follows the stance leg, a quarter cycle from the arms."""

import numpy as np

from imubench import rotations as rot
from imubench.data.synth.body import SKELETONS, Body, forward_kinematics
from imubench.data.synth.field import FieldProfile, MagneticField, earth_field
from imubench.data.synth.motion import GAIT_SWAY, Style, generate_motion
from imubench.data.synth.sensors import SensorMotion, ideal_readings, mount_positions, nominal_mounting


def _walk(family: str, seed: int, duration: float = 40.0):
    model = SKELETONS[family]
    body = Body(model, 1.78)
    rng = np.random.default_rng(seed)
    style = Style.draw(rng, len(model.channel_names()))
    motion = generate_motion(body, "circuit", duration, rng, style, (0.3, -0.2), 40.0)
    sm = SensorMotion.rigid(nominal_mounting(model.segments), mount_positions(body))
    return body, motion, sm


def _lateral(body, q, pos, seg):
    """A segment origin's sideways (to the left of the walking direction) position about its 1-s mean (m)."""
    i = body.model.segments.index(seg)
    fwd = rot.rotate(q[:, 0], np.broadcast_to([1.0, 0.0, 0.0], q.shape[:1] + (3,)))[:, :2]
    box = np.ones(60) / 60
    fwd = np.stack([np.convolve(fwd[:, k], box, mode="same") for k in range(2)], -1)
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], -1)
    p = pos[:, i, :2] - np.stack([np.convolve(pos[:, i, k], box, mode="same") for k in range(2)], -1)
    return (p * left).sum(1)


def test_pelvis_shifts_towards_the_stance_leg_at_mid_stance():
    body, motion, _ = _walk("mtwawinda", 3)
    t = np.arange(10 * 60, 44 * 60) / 60.0
    ch = motion.channels(t)
    q, pos = forward_kinematics(body, ch)
    lat = _lateral(body, q, pos, "pelvis")
    names = body.model.channel_names()
    hip = {s: ch[:, names.index(f"{s}_upper_leg.flex")] for s in ("right", "left")}
    moving = np.convolve(np.abs(np.gradient(hip["right"])), np.ones(60) / 60, mode="same") > 0.5 * np.median(
        np.abs(np.gradient(hip["right"]))
    )
    for side, sign in (("right", -1.0), ("left", 1.0)):
        x = hip[side] - np.convolve(hip[side], np.ones(60) / 60, mode="same")
        # mid-stance: the stance hip extends through its mean angle (leg under the body)
        mid = np.flatnonzero((x[:-1] > 0) & (x[1:] <= 0) & moving[:-1])
        mid = mid[(mid > 60) & (mid < t.size - 60)]
        assert mid.size > 10, side
        # towards the stance leg, by about the sway amplitude (the obliquity rolls the pelvis about its centre)
        assert sign * np.median(lat[mid]) > 0.6 * GAIT_SWAY, (side, np.median(lat[mid]))
    inner = slice(60, -60)  # away from the ends of the 1-s running mean
    assert np.percentile(np.abs(lat[inner][moving[inner]]), 90) < 0.04  # no more than the CoM sway of human gait


def test_walking_arms_and_legs_get_no_systematic_dc_error_along_their_vertical():
    # The frontal-plane sway used to be in phase with the sagittal arm swing (±5 mrad on the arms), which
    # Mahony's integral term ramps into heading drift; with the sway following the stance leg it is small.
    fieldm = MagneticField(earth_field(FieldProfile()), np.zeros((0, 3)), np.zeros((0, 3)))
    t = np.arange(8 * 60, 45 * 60) / 60.0
    for family in ("mtwawinda", "ergowear"):
        body, motion, sm = _walk(family, 4)
        r = ideal_readings(body, motion, sm, fieldm, t)
        a = r.acc / np.linalg.norm(r.acc, axis=-1, keepdims=True)
        v = rot.rotate_inverse(r.q_sens, np.broadcast_to([0.0, 0.0, 1.0], a.shape))
        d = (np.cross(a, v).mean(0) * v.mean(0)).sum(-1)
        for i, seg in enumerate(body.model.segments):
            if "upper_arm" in seg or "forearm" in seg or "upper_leg" in seg:
                assert abs(d[i]) < 2.5e-3, (family, seg, d[i])
