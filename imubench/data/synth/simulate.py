"""Simulate one trial end to end: motion → sensors → hardware errors → the paper's pre-processing.

The pre-processing uses :mod:`imubench.data.preprocess`, the same functions the CIP importer uses:
interpolation of dropped packets, resampling to 60 Hz, offline bias/scale calibration, static N-pose
calibration (gyro bias, acc and mag magnitudes), static sensor-to-segment calibration from gravity,
removal of the first 5 s.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data import preprocess as pp
from imubench.data.synth.body import SKELETONS, Body
from imubench.data.synth.field import FieldProfile, MagneticField, disturbance_ut, near_sources, room_field
from imubench.data.synth.motion import NPOSE_SECONDS, Style, generate_motion
from imubench.data.synth.population import MIN_DURATION, OUTPUT_FS, TrialPlan, subject_height
from imubench.data.synth.profiles import HardwareProfile
from imubench.data.synth.sensors import (
    DeviceErrors,
    G,
    SensorMotion,
    draw_sensor_motion,
    hard_iron_drift,
    ideal_readings,
    measure,
    mount_positions,
    nominal_mounting,
)
from imubench.data.trial import Trial

Array = NDArray[np.float64]


def _crc(s: str) -> int:
    return zlib.crc32(s.encode())


@dataclass
class Subject:
    """A simulated subject: body, movement style and (for strapped sensors) a fixed mounting."""

    id: str
    body: Body
    style: Style
    mount_rot: Array
    mount_r: Array
    s2s_estimate: Array | None = None


@dataclass
class SimContext:
    """Everything shared by the trials of one dataset: profile, devices, room field and subjects."""

    family: str
    profile: HardwareProfile
    seed: int
    devices: DeviceErrors = field(init=False)
    device_calib: DeviceErrors = field(init=False)
    room: MagneticField = field(init=False)
    subjects: dict[str, Subject] = field(default_factory=dict)

    def __post_init__(self) -> None:
        S = len(SKELETONS[self.family].segments)
        rng = self.rng("devices")
        self.devices = DeviceErrors.draw(self.profile, rng, S)
        self.device_calib = self.devices.estimate(self.profile.calib_residual, rng)
        self.room = room_field(self.profile.field, self.rng("room"))

    def rng(self, *keys: str) -> np.random.Generator:
        """A generator that depends only on the seed, the dataset and ``keys`` (order-independent streams)."""
        return np.random.default_rng([self.seed, _crc(self.family), *(_crc(k) for k in keys)])

    def subject(self, sid: str) -> Subject:
        if sid not in self.subjects:
            model = SKELETONS[self.family]
            body = Body(model, subject_height(self.family, sid, self.seed))
            rng = self.rng("subject", sid)
            style = Style.draw(rng, len(model.channel_names()))
            mr, mp = _mounting(body, self.profile, rng)
            self.subjects[sid] = Subject(sid, body, style, mr, mp)
        return self.subjects[sid]


def _mounting(body: Body, profile: HardwareProfile, rng: np.random.Generator) -> tuple[Array, Array]:
    segs = body.model.segments
    S = len(segs)
    off = rng.standard_normal((S, 3)) * np.deg2rad(profile.mount_deg)
    s2s = rot.multiply(nominal_mounting(segs), rot.from_rotvec(off))
    r = mount_positions(body) + profile.mount_pos_m * rng.standard_normal((S, 3))
    return s2s, r


def _sample_times(profile: HardwareProfile, duration: float, rng: np.random.Generator) -> tuple[Array, Array]:
    """True sampling instants and recorded time stamps (s) for ``duration`` s at the profile's rate."""
    n = int(np.floor(duration * profile.fs)) + 1
    rate = profile.fs * (1.0 + profile.clock_error * rng.standard_normal())
    t_true = np.arange(n) / rate
    stamps = t_true + profile.jitter_s * rng.standard_normal(n)
    # Stamps of a real logger never go backwards; keep them strictly increasing.
    stamps = np.maximum.accumulate(stamps) + np.arange(n) * 1e-9
    return t_true, stamps


def _drops(profile: HardwareProfile, n: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Row mask of received packets (False = lost); bursts are capped at 30 samples, never the first."""
    ok = np.ones(n, dtype=bool)
    if profile.drop_rate <= 0:
        return ok
    starts = np.flatnonzero(rng.random(n) < profile.drop_rate)
    for s in starts:
        length = min(int(rng.geometric(1.0 / max(profile.drop_burst, 1.0))), 30)
        ok[max(s, 1) : s + length] = False
    ok[-1] = True  # keep the end so the recording's length is known (the real parser truncates otherwise)
    return ok


def preprocess_raw(
    acc: Array,
    gyr: Array,
    mag: Array,
    stamps: Array,
    received: NDArray[np.bool_],
    profile: HardwareProfile,
    ctx: SimContext,
    manual: Array,
    s2s: Array | None,
    segments: tuple[str, ...],
) -> tuple[Array, Array, Array, Array, Array, slice]:
    """The paper's pipeline on raw readings; returns ``acc (g), gyr, mag (norm), t_out, s2s, keep``.

    ``t_out`` are the 60 Hz output times (s, recorder clock) before trimming, ``keep`` the slice that drops
    the N-pose seconds.
    """
    x = np.concatenate([acc, gyr, mag], axis=-1)
    x[~received] = np.nan
    x, still = pp.interpolate_missing(x, received)
    t_rec, _ = pp.interpolate_missing(np.where(received, stamps, np.nan), received)
    if np.any(still):
        raise RuntimeError("simulated packet losses exceeded the interpolation limits")
    if profile.resample:
        t_out = pp.uniform_times(t_rec[0], t_rec[-1], OUTPUT_FS)
        x = pp.resample_vectors(t_rec, x, t_out)
    else:
        t_out = t_rec
    acc, gyr, mag = x[..., 0:3], x[..., 3:6], x[..., 6:9]
    dc = ctx.device_calib
    acc = pp.apply_affine_calibration(acc, dc.acc_gain, dc.acc_bias)
    gyr = pp.apply_affine_calibration(gyr, dc.gyr_gain, np.zeros_like(dc.acc_bias))
    mag = pp.apply_affine_calibration(mag, dc.mag_gain, dc.hard_iron)
    window = pp.calibration_window(acc.shape[0], OUTPUT_FS, NPOSE_SECONDS)
    cal = pp.static_calibration(acc, gyr, mag, window)
    S = acc.shape[1]
    cal = pp.StaticCalibration(
        acc_norm=cal.acc_norm if profile.acc_norm_from_npose else np.full(S, G),
        gyr_bias=cal.gyr_bias if profile.gyro_bias_from_npose else np.zeros((S, 3)),
        mag_norm=cal.mag_norm,
    )
    acc, gyr, mag = pp.apply_calibration(acc, gyr, mag, cal)
    if s2s is None:
        s2s = pp.static_s2s(acc[window].mean(axis=0), manual=manual, pose=pp.npose(segments))
    acc, gyr, mag = (pp.apply_s2s(v, s2s) for v in (acc, gyr, mag))
    keep = pp.trim_calibration(acc.shape[0], OUTPUT_FS, NPOSE_SECONDS)
    return acc, gyr, mag, t_out, s2s, keep


def _subject_s2s(ctx: SimContext, subj: Subject) -> Array:
    """Fixed per-subject s2s from a static N-pose calibration recording of that subject."""
    if subj.s2s_estimate is None:
        rng = ctx.rng("subject-calibration", subj.id)
        motion = generate_motion(subj.body, "calibration", 1.0, rng, subj.style)
        sm = SensorMotion.rigid(subj.mount_rot, subj.mount_r)
        t = np.arange(int(NPOSE_SECONDS * ctx.profile.fs)) / ctx.profile.fs
        ideal = ideal_readings(subj.body, motion, sm, ctx.room, t)
        acc, _, _ = measure(ideal, ctx.devices, ctx.profile, rng, ctx.profile.fs)
        acc = pp.apply_affine_calibration(acc, ctx.device_calib.acc_gain, ctx.device_calib.acc_bias)
        segs = subj.body.model.segments
        subj.s2s_estimate = pp.static_s2s(acc.mean(axis=0), manual=nominal_mounting(segs), pose=pp.npose(segs))
    return subj.s2s_estimate


def calibration_spot(
    fp: FieldProfile, room: MagneticField, rng: np.random.Generator, more: np.random.Generator | None = None
) -> tuple[float, float]:
    """Where a trial starts (m, NWU): the magnetically cleanest of ``fp.start_candidates`` random spots.

    Experimenters have subjects stand for the N-pose in an open part of the lab; spots are drawn within
    ±40 % of the room's extent, the first from ``rng``, the others from ``more`` (default ``rng``) so that
    a profile without candidates keeps the trial's random stream.
    """
    first = rng.uniform(-0.4, 0.4, (1, 2))
    n_more = max(fp.start_candidates, 1) - 1
    cands = np.vstack([first, (more or rng).uniform(-0.4, 0.4, (n_more, 2))]) * fp.extent_m
    best = 0
    if len(cands) > 1:
        best = int(np.argmin([disturbance_ut(room, (float(x), float(y))) for x, y in cands]))
    return float(cands[best, 0]), float(cands[best, 1])


def simulate_trial(ctx: SimContext, plan: TrialPlan, scale: float) -> Trial:
    """Simulate and pre-process one trial; returns it at 60 Hz with the N-pose seconds removed."""
    profile = ctx.profile
    subj = ctx.subject(plan.subject)
    body = subj.body
    rng = ctx.rng("trial", plan.id)
    duration = max(plan.duration * scale, MIN_DURATION)
    fp = profile.field
    xy = calibration_spot(fp, ctx.room, rng, ctx.rng("calibration-spot", plan.id))
    heading = float(rng.uniform(-180.0, 180.0))
    # Shorter, not faster: a trial shorter than its plan (scale < 1) records the opening seconds of the
    # full-length movement and sensor motion (soft tissue, slips) instead of a whole movement squeezed into
    # a few seconds (issue 13). At scale >= 1 both are generated for the trial's own length, as before.
    motion = generate_motion(body, plan.sequence, max(duration, plan.duration), rng, subj.style, xy, heading)
    recorded = min(motion.duration, NPOSE_SECONDS + duration)
    if profile.mount_per_trial:
        mount_rot, mount_r = _mounting(body, profile, rng)
    else:
        mount_rot, mount_r = subj.mount_rot, subj.mount_r
    sm = draw_sensor_motion(body, motion, profile, rng, mount_rot, mount_r)
    fieldm = ctx.room.with_sources(*near_sources(fp, rng, xy, heading))
    t_true, stamps = _sample_times(profile, recorded, rng)
    ideal = ideal_readings(body, motion, sm, fieldm, t_true)
    acc, gyr, mag = measure(ideal, ctx.devices, profile, rng, profile.fs)
    mag += hard_iron_drift(profile, rng, t_true, NPOSE_SECONDS, mag.shape[1])
    received = _drops(profile, t_true.size, rng)
    segs = body.model.segments
    # "true" (the ideal variant): the true sensor-to-segment rotation, no calibration.
    fixed = {"true": mount_rot, "trial": None}.get(profile.s2s) if profile.s2s != "subject" else _subject_s2s(ctx, subj)
    acc, gyr, mag, t_out, _, keep = preprocess_raw(
        acc, gyr, mag, stamps, received, profile, ctx, nominal_mounting(segs), fixed, segs
    )
    if profile.resample or profile.clock_error or profile.jitter_s:
        # Reference from the (synchronised) motion capture at the output instants.
        from imubench.data.synth.body import forward_kinematics

        q_seg, p_seg = forward_kinematics(body, motion.channels(t_out))
    else:
        q_seg, p_seg = ideal.q_seg, ideal.p_seg
    return Trial(
        id=plan.id,
        subject=plan.subject,
        sequence=plan.sequence,
        repetition=plan.repetition,
        fs=OUTPUT_FS,
        segments=segs,
        acc=acc[keep].astype(np.float32),
        gyr=gyr[keep].astype(np.float32),
        mag=mag[keep].astype(np.float32),
        quat=rot.canonical(q_seg[keep]).astype(np.float32),
        pos=p_seg[keep].astype(np.float32),
    )
