"""Simulated sensors: where each sensor sits, how it moves, what it reads, and the hardware errors.

Readings come from the kinematics, never from noise around the reference:

- gyroscope = mean angular velocity of the sensor frame over ``(t[k-1], t[k]]`` (rad/s, sensor frame);
- accelerometer = specific force ``R_sᵀ (p̈_s + g·up)`` from a central second difference of the sensor
  position (m/s², sensor frame; a resting sensor with z up reads +9.81 on z);
- magnetometer = the field model at the sensor position, rotated into the sensor frame (µT).

The sensor frame is ``q_sensor = q_segment ⊗ s2s(t)`` (``s2s`` maps sensor-frame vectors into the segment
frame); ``s2s(t)`` is the mounting rotation times slip and skin-motion rotations. The sensor position is
the segment origin plus the mounting offset and skin displacement (segment frame) plus soft-tissue wobble.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from imubench import rotations as rot
from imubench.data.synth import bspline
from imubench.data.synth.body import Body, forward_kinematics
from imubench.data.synth.field import MagneticField
from imubench.data.synth.motion import KNOT_RATE, Motion
from imubench.data.synth.profiles import HardwareProfile
from imubench.rotations_numba import qmul_tuple, qrotate_tuple

Array = NDArray[np.float64]

G = 9.80665
UP = np.array([0.0, 0.0, 1.0])
#: Step (s) of the central difference that gives the sensor acceleration.
ACC_STEP = 2e-4


@functools.lru_cache(maxsize=8)
def _nominal_mounting(segments: tuple[str, ...]) -> Array:
    return _build_nominal(segments)


def nominal_mounting(segments: tuple[str, ...]) -> Array:
    """Nominal sensor-to-segment rotations ``(S, 4)`` of each placement (what the "manual" s2s assumes).

    Trunk sensors sit on the back with their z axis pointing backwards; limb sensors lie on the limb with
    z pointing out of the skin; the Ergowear garment's axes follow its manual alignment (hipose).
    """
    return _nominal_mounting(tuple(segments)).copy()


def _build_nominal(segments: tuple[str, ...]) -> Array:
    """Nominal sensor-to-segment rotations ``(S, 4)`` of each placement (what the "manual" s2s assumes).

    Trunk sensors sit on the back with their z axis pointing backwards; limb sensors lie on the limb with
    z pointing out of the skin; the Ergowear garment's axes follow its manual alignment (hipose).
    """
    out = rot.identity((len(segments),))
    for i, s in enumerate(segments):
        if s in ("pelvis", "t8", "stern", "neck", "head"):
            out[i] = rot.from_euler_xyz(np.array([-np.pi / 2, 0.0, np.pi / 2]))
        elif s.startswith("right") and ("arm" in s or "hand" in s or "shoulder" in s):
            out[i] = rot.from_euler_xyz(np.array([-np.pi / 2, 0.0, 0.0]))
        elif s.startswith("left") and ("arm" in s or "hand" in s or "shoulder" in s):
            out[i] = rot.from_euler_xyz(np.array([-np.pi / 2, 0.0, np.pi]))
        elif "upper_leg" in s:
            out[i] = rot.from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2 if s.startswith("right") else -np.pi / 2)
        elif "lower_leg" in s:
            out[i] = rot.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    return out


def mount_positions(body: Body) -> Array:
    """Nominal sensor positions ``(S, 3)`` in each segment frame (m): along the bone, on the skin surface."""
    out = np.zeros((len(body.model.segments), 3))
    bones = body.bones
    for i, s in enumerate(body.model.segments):
        if s in ("pelvis", "t8", "stern"):
            out[i] = 0.4 * bones[i] + np.array([-0.11, 0.0, 0.0]) * body.scale
        elif s in ("neck", "head"):
            out[i] = 0.8 * bones[i] + np.array([-0.06, 0.0, 0.0]) * body.scale
        elif "upper_leg" in s:
            out[i] = 0.5 * bones[i] + np.array([0.0, -0.08 if s.startswith("right") else 0.08, 0.0]) * body.scale
        elif "lower_leg" in s:
            out[i] = 0.45 * bones[i] + np.array([0.05, 0.0, 0.0]) * body.scale
        elif "foot" in s:
            out[i] = 0.5 * bones[i] + np.array([0.0, 0.0, 0.05]) * body.scale
        else:
            out[i] = 0.6 * bones[i] + np.array([0.0, 0.0, 0.04]) * body.scale
    return out


@dataclass
class SensorMotion:
    """How every sensor moves relative to its segment during one trial.

    ``s2s`` ``(S, 4)`` base mounting rotation; ``r`` ``(S, 3)`` base mounting position (segment frame, m);
    ``rot_knots`` ``(K, S·3)`` slip + skin rotation vectors (rad) and ``pos_knots`` ``(K, S·3)`` skin
    displacements (m) on the motion's knot grid; ``wobble`` rows ``(t0, segment, amplitude m, dx, dy, dz)``.
    """

    s2s: Array
    r: Array
    rot_knots: Array
    pos_knots: Array
    wobble: Array
    wobble_hz: float = 18.0

    @staticmethod
    def rigid(s2s: Array, r: Array) -> SensorMotion:
        """Sensors fixed to their segments (no slip, no soft tissue)."""
        S = s2s.shape[0]
        return SensorMotion(s2s, r, np.zeros((2, S * 3)), np.zeros((2, S * 3)), np.zeros((0, 6)))


def _wobble_disp(w: Array, hz: float, t: Array, S: int) -> Array:
    """World-frame soft-tissue wobble displacement ``(len(t), S, 3)``: C2 windowed damped sinusoids."""
    out = np.zeros((t.size, S, 3))
    if w.shape[0] == 0:
        return out
    omega = 2 * np.pi * hz
    tau = 0.035  # wobble envelope time constant (s): a few cycles, as measured for thigh/shank tissue
    for t0, seg, amp, dx, dy, dz in w:
        sel = np.flatnonzero((t >= t0) & (t < t0 + 12 * tau))  # t need not be sorted
        if sel.size == 0:
            continue
        s = t[sel] - t0
        env = (s / tau) ** 2 * np.exp(2.0 - 2.0 * s / tau)  # starts with zero value, slope and curvature
        out[sel, int(seg)] += (amp * env * np.sin(omega * s))[:, None] * np.array([dx, dy, dz])
    return out


@njit(cache=True)
def _sensor_kernel(q_seg, p_seg, s2s, q_slip, r, dp, wobble, q_sens, p_sens):  # pragma: no cover - compiled
    """Sensor poses from segment poses, into ``q_sens`` ``(M, S, 4)`` and ``p_sens`` ``(M, S, 3)`` (m).

    ``q_seg`` ``(M, S, 4)``/``p_seg`` ``(M, S, 3)`` segment→world poses, ``s2s`` ``(S, 4)`` base mounting,
    ``q_slip`` ``(M, S, 4)`` slip and skin rotations, ``r`` ``(S, 3)`` mounting offset and ``dp`` ``(M, S, 3)``
    skin displacement (segment frame, m), ``wobble`` ``(M, S, 3)`` world displacement (m). Per sample:
    ``q_sens = q_seg ⊗ (s2s ⊗ q_slip)`` and ``p_sens = p_seg + q_seg (r + dp) + wobble``, with the
    operations of the numpy expressions in the same order.
    """
    n, n_seg = q_seg.shape[0], q_seg.shape[1]
    for m in range(n):
        for i in range(n_seg):
            qs = (q_seg[m, i, 0], q_seg[m, i, 1], q_seg[m, i, 2], q_seg[m, i, 3])
            s2s_t = qmul_tuple(
                (s2s[i, 0], s2s[i, 1], s2s[i, 2], s2s[i, 3]),
                (q_slip[m, i, 0], q_slip[m, i, 1], q_slip[m, i, 2], q_slip[m, i, 3]),
            )
            q_sens[m, i, 0], q_sens[m, i, 1], q_sens[m, i, 2], q_sens[m, i, 3] = qmul_tuple(qs, s2s_t)
            v0, v1, v2 = qrotate_tuple(qs, r[i, 0] + dp[m, i, 0], r[i, 1] + dp[m, i, 1], r[i, 2] + dp[m, i, 2])
            p_sens[m, i, 0] = p_seg[m, i, 0] + v0 + wobble[m, i, 0]
            p_sens[m, i, 1] = p_seg[m, i, 1] + v1 + wobble[m, i, 1]
            p_sens[m, i, 2] = p_seg[m, i, 2] + v2 + wobble[m, i, 2]


def sensor_poses(body: Body, motion: Motion, sm: SensorMotion, t: Array) -> tuple[Array, Array, Array, Array]:
    """Segment and sensor poses at times ``t`` (s).

    Returns ``q_seg`` ``(M, S, 4)``, ``p_seg`` ``(M, S, 3)`` (segment origins, m), ``q_sens`` ``(M, S, 4)``
    (sensor→world) and ``p_sens`` ``(M, S, 3)`` (m).
    """
    q_seg, p_seg = forward_kinematics(body, motion.channels(t))
    S = q_seg.shape[1]
    rv = bspline.evaluate(sm.rot_knots, motion.spacing, t).reshape(t.size, S, 3)
    dp = bspline.evaluate(sm.pos_knots, motion.spacing, t).reshape(t.size, S, 3)
    q_sens = np.empty_like(q_seg)
    p_sens = np.empty_like(p_seg)
    _sensor_kernel(
        q_seg,
        p_seg,
        np.ascontiguousarray(sm.s2s, dtype=np.float64),
        rot.from_rotvec(rv),
        np.ascontiguousarray(sm.r, dtype=np.float64),
        np.ascontiguousarray(dp),
        _wobble_disp(sm.wobble, sm.wobble_hz, t, S),
        q_sens,
        p_sens,
    )
    return q_seg, p_seg, q_sens, p_sens


@njit(cache=True)
def _gyr_acc_kernel(q_sens, q_first, p_sens, p_minus, p_plus, step2, g, dq, acc):  # pragma: no cover
    """Interval rotations and specific forces from sensor poses ``(M, S, 4)``/``(M, S, 3)``.

    ``dq[k] = q_sens[k-1]* ⊗ q_sens[k]`` (``q_first`` ``(S, 4)`` stands before the first sample) and
    ``acc = q_sens* ((p_plus − 2 p_sens + p_minus) / step2 + g·up)`` (m/s², sensor frame; ``step2`` the
    squared difference step, s², ``g`` m/s²); the operations of the numpy expressions in the same order
    (``+ 0.0`` is the zero horizontal part of ``g·up``).
    """
    n, n_seg = q_sens.shape[0], q_sens.shape[1]
    for m in range(n):
        for i in range(n_seg):
            if m == 0:
                pw, px, py, pz = q_first[i, 0], q_first[i, 1], q_first[i, 2], q_first[i, 3]
            else:
                pw, px, py, pz = q_sens[m - 1, i, 0], q_sens[m - 1, i, 1], q_sens[m - 1, i, 2], q_sens[m - 1, i, 3]
            q = (q_sens[m, i, 0], q_sens[m, i, 1], q_sens[m, i, 2], q_sens[m, i, 3])
            dq[m, i, 0], dq[m, i, 1], dq[m, i, 2], dq[m, i, 3] = qmul_tuple((pw, -px, -py, -pz), q)
            a0 = (p_plus[m, i, 0] - 2.0 * p_sens[m, i, 0] + p_minus[m, i, 0]) / step2 + 0.0
            a1 = (p_plus[m, i, 1] - 2.0 * p_sens[m, i, 1] + p_minus[m, i, 1]) / step2 + 0.0
            a2 = (p_plus[m, i, 2] - 2.0 * p_sens[m, i, 2] + p_minus[m, i, 2]) / step2 + g
            acc[m, i, 0], acc[m, i, 1], acc[m, i, 2] = qrotate_tuple((q[0], -q[1], -q[2], -q[3]), a0, a1, a2)


@njit(cache=True)
def _rotate_inverse_kernel(q, v, out):  # pragma: no cover - compiled
    """World vectors ``v`` ``(N, 3)`` into the frames ``q`` ``(N, 4)``: ``q* ⊗ v ⊗ q``, into ``out`` ``(N, 3)``."""
    for k in range(q.shape[0]):
        conj = (q[k, 0], -q[k, 1], -q[k, 2], -q[k, 3])
        out[k, 0], out[k, 1], out[k, 2] = qrotate_tuple(conj, v[k, 0], v[k, 1], v[k, 2])


@dataclass
class IdealReadings:
    """Error-free sensor readings at sample times ``t`` ``(M,)`` and the truth they come from.

    ``gyr`` rad/s, ``acc`` m/s² (specific force), ``mag`` µT, all ``(M, S, 3)`` in the sensor frame;
    ``q_seg``/``p_seg`` reference segment orientations/origins, ``q_sens``/``p_sens`` sensor poses.
    """

    t: Array
    gyr: Array
    acc: Array
    mag: Array
    q_seg: Array
    p_seg: Array
    q_sens: Array
    p_sens: Array


def ideal_readings(body: Body, motion: Motion, sm: SensorMotion, fieldm: MagneticField, t: Array) -> IdealReadings:
    """Simulate error-free gyroscope, accelerometer and magnetometer readings at times ``t`` (s)."""
    t = np.asarray(t, dtype=np.float64)
    M = t.size
    dt0 = t[1] - t[0] if M > 1 else 1e-2
    # One kinematics pass over the sample times, the times ± the difference step, and one earlier instant.
    t_all = np.concatenate([t, t - ACC_STEP, t + ACC_STEP, t[:1] - dt0])
    q_seg_all, p_seg_all, q_sens_all, p_all = sensor_poses(body, motion, sm, t_all)
    q_seg, p_seg, q_sens, p_sens = q_seg_all[:M], p_seg_all[:M], q_sens_all[:M], p_all[:M]
    # Gyro: mean rate over the interval ending at each sample (the first uses the interval before it).
    # Acc: central second difference of the sensor position, plus gravity, in the sensor frame.
    dq = np.empty_like(q_sens)
    acc = np.empty_like(p_sens)
    _gyr_acc_kernel(
        q_sens, q_sens_all[-1], p_sens, p_all[M : 2 * M], p_all[2 * M : 3 * M], ACC_STEP**2, G * UP[2], dq, acc
    )
    dts = np.diff(np.concatenate([t[:1] - dt0, t]))
    gyr = rot.to_rotvec(dq) / dts[:, None, None]
    b = fieldm.at(p_sens).reshape(-1, 3)
    mag = np.empty_like(b)
    _rotate_inverse_kernel(q_sens.reshape(-1, 4), b, mag)
    mag = mag.reshape(p_sens.shape)
    return IdealReadings(t, gyr, acc, mag, q_seg, p_seg, q_sens, p_sens)


def draw_sensor_motion(
    body: Body, motion: Motion, profile: HardwareProfile, rng: np.random.Generator, mount_rot: Array, mount_r: Array
) -> SensorMotion:
    """Slip, skin motion and wobble of every sensor for one trial, on top of the mounting ``(S, 4)``/``(S, 3)``."""
    K = motion.knots.shape[0]
    S = mount_rot.shape[0]
    dt = motion.spacing
    rv = np.zeros((K, S, 3))
    # Slow slip of a loose garment (random walk), only after the N-pose so calibration sees the start pose.
    t = np.arange(K) * dt
    after = (t > 5.0).astype(float)[:, None, None]
    if profile.slip_rw_deg > 0:
        steps = rng.standard_normal((K, S, 3)) * np.deg2rad(profile.slip_rw_deg) * np.sqrt(dt)
        steps[..., :2] *= 0.4  # garments mostly twist about the limb
        rv += np.cumsum(steps * after, axis=0)
    if profile.slip_events_per_min > 0 and profile.slip_event_deg > 0:
        n = rng.poisson(profile.slip_events_per_min * motion.duration / 60.0 * S)
        for _ in range(n):
            s = rng.integers(S)
            t0 = rng.uniform(6.0, max(6.1, motion.duration))
            axis = rng.standard_normal(3) * np.array([0.4, 0.4, 1.0])
            jump = axis / np.linalg.norm(axis) * np.deg2rad(profile.slip_event_deg) * rng.uniform(0.3, 1.5)
            rv[:, s] += bspline.smoothstep((t - t0) / 0.3)[:, None] * jump
    # Skin motion: band-limited, stronger when the body moves fast (channel speed as a proxy).
    speed = np.linalg.norm(np.diff(motion.knots[:, 6:], axis=0, prepend=motion.knots[:1, 6:]), axis=1) / dt
    activity = (0.2 + speed / (np.median(speed) + 50.0))[:, None]
    if profile.sta_rot_deg > 0:
        n = bspline.lowpass_noise(rng, K, S * 3, KNOT_RATE, 3.0).reshape(K, S, 3)
        rv += np.deg2rad(profile.sta_rot_deg) * n * activity[..., None]
    dp = np.zeros((K, S, 3))
    if profile.sta_pos_m > 0:
        dp = profile.sta_pos_m * bspline.lowpass_noise(rng, K, S * 3, KNOT_RATE, 3.0).reshape(K, S, 3)
        dp *= activity[..., None]
    wob = np.zeros((0, 6))
    if profile.wobble_g > 0 and motion.impacts.shape[0]:
        segs = body.model.segments
        gain = {"foot": 1.0, "lower_leg": 0.7, "upper_leg": 0.45, "pelvis": 0.25}
        rows = []
        for t0, seg, strength in motion.impacts:
            name = segs[int(seg)]
            g = next((v for k, v in gain.items() if k in name), 0.15)
            amp = profile.wobble_g * G * g * strength * rng.uniform(0.6, 1.3) / (2 * np.pi * profile.wobble_hz) ** 2
            d = np.array([0.0, 0.0, 1.0]) + 0.5 * rng.standard_normal(3)
            rows.append([t0, seg, amp, *(d / np.linalg.norm(d))])
        wob = np.array(rows)
    return SensorMotion(mount_rot, mount_r, rv.reshape(K, S * 3), dp.reshape(K, S * 3), wob, profile.wobble_hz)


@dataclass(frozen=True)
class DeviceErrors:
    """Deterministic errors of a set of ``S`` devices: gains ``(S, 3, 3)`` (I + scale + misalignment), biases.

    ``acc_gain``, ``gyr_gain``, ``mag_gain`` map true to measured (``x_meas = gain @ x + offset``);
    ``acc_bias`` m/s² and ``hard_iron`` µT ``(S, 3)``.
    """

    acc_gain: Array
    gyr_gain: Array
    mag_gain: Array
    acc_bias: Array
    hard_iron: Array

    @staticmethod
    def draw(profile: HardwareProfile, rng: np.random.Generator, S: int) -> DeviceErrors:
        def gain(scale: float, mis: float) -> Array:
            g = np.eye(3)[None] + mis * rng.standard_normal((S, 3, 3))
            g[:, np.arange(3), np.arange(3)] = 1.0 + scale * rng.standard_normal((S, 3))
            return g

        return DeviceErrors(
            acc_gain=gain(profile.scale, profile.misalignment),
            gyr_gain=gain(profile.scale, profile.misalignment),
            mag_gain=gain(profile.soft_iron, profile.soft_iron / 2),
            acc_bias=profile.acc_bias_g * G * rng.standard_normal((S, 3)),
            hard_iron=profile.hard_iron_ut * rng.standard_normal((S, 3)),
        )

    def estimate(self, residual: float, rng: np.random.Generator) -> DeviceErrors:
        """An offline calibration of these errors that leaves about ``residual`` of each one uncorrected."""
        if residual >= 1.0:
            S = self.acc_bias.shape[0]
            eye = np.broadcast_to(np.eye(3), (S, 3, 3)).copy()
            return DeviceErrors(eye, eye.copy(), eye.copy(), np.zeros((S, 3)), np.zeros((S, 3)))

        def est(true: Array, ident: Array | float) -> Array:
            err = true - ident
            return ident + err * (1.0 - residual * rng.uniform(-1.0, 1.0, err.shape))

        eye = np.eye(3)[None]
        return DeviceErrors(
            acc_gain=est(self.acc_gain, eye),
            gyr_gain=est(self.gyr_gain, eye),
            mag_gain=est(self.mag_gain, eye),
            acc_bias=est(self.acc_bias, 0.0),
            hard_iron=est(self.hard_iron, 0.0),
        )


@njit(cache=True)
def _gain_kernel(gain, x, out):  # pragma: no cover - compiled
    """``out[m, s] = gain[s] @ x[m, s]``: gains ``(S, 3, 3)``, readings ``x`` and ``out`` ``(M, S, 3)``.

    Rounded exactly as ``np.einsum("sij,msj->msi", gain, x)``: its 3-term inner loop adds the products in
    SIMD lanes and then pairs the lanes, ``(g0 x0 + g2 x2) + g1 x1``, into a zero-initialised output (``+ 0.0``).
    """
    n, n_seg = x.shape[0], x.shape[1]
    for m in range(n):
        for s in range(n_seg):
            x0, x1, x2 = x[m, s, 0], x[m, s, 1], x[m, s, 2]
            for i in range(3):
                out[m, s, i] = ((gain[s, i, 0] * x0 + gain[s, i, 2] * x2) + gain[s, i, 1] * x1) + 0.0


def _apply_gain(gain: Array, x: Array) -> Array:
    """Gains ``(S, 3, 3)`` applied to readings ``(M, S, 3)`` (compiled ``einsum("sij,msj->msi")``, same bits)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    _gain_kernel(np.ascontiguousarray(gain, dtype=np.float64), x, out)
    return out


def measure(
    ideal: IdealReadings, dev: DeviceErrors, profile: HardwareProfile, rng: np.random.Generator, fs: float
) -> tuple[Array, Array, Array]:
    """Raw readings ``(acc m/s², gyr rad/s, mag µT)`` ``(M, S, 3)``: gains, biases, noise, saturation."""
    M, S, _ = ideal.acc.shape
    bw = np.sqrt(fs / 2.0)
    gb = np.deg2rad(profile.gyr_bias_dps) * rng.standard_normal((1, S, 3))
    if profile.gyr_bias_rw_dps > 0:
        gb = gb + np.cumsum(rng.standard_normal((M, S, 3)), axis=0) * np.deg2rad(profile.gyr_bias_rw_dps) / np.sqrt(fs)
    gyr = _apply_gain(dev.gyr_gain, ideal.gyr) + gb
    gyr += np.deg2rad(profile.gyr_noise_dps_rthz) * bw * rng.standard_normal((M, S, 3))
    acc = _apply_gain(dev.acc_gain, ideal.acc) + dev.acc_bias
    acc += profile.acc_noise_ug_rthz * 1e-6 * G * bw * rng.standard_normal((M, S, 3))
    mag = _apply_gain(dev.mag_gain, ideal.mag) + dev.hard_iron
    mag += profile.mag_noise_ut * rng.standard_normal((M, S, 3))
    gr = np.deg2rad(profile.gyr_range_dps)
    return (
        np.clip(acc, -profile.acc_range_g * G, profile.acc_range_g * G),
        np.clip(gyr, -gr, gr),
        np.clip(mag, -profile.mag_range_ut, profile.mag_range_ut),
    )


def hard_iron_drift(profile: HardwareProfile, rng: np.random.Generator, t: Array, t0: float, S: int) -> Array:
    """Per-trial hard-iron error ``(len(t), S, 3)`` µT: a constant ``hard_iron_trial_ut`` offset plus a drift.

    The drift is zero until ``t0`` s (the N-pose calibration sees the offset of that moment), then a random
    walk of ``hard_iron_rw_ut`` µT/√s whose strength varies between sensors and trials (log-normal, spread
    0.6): the garment's battery and radio currents change with load and its electronics warm up against the
    body, so the offset the calibration saw no longer holds later in a trial. The offset lives in the sensor
    frame (it rotates with the sensor, unlike the room's disturbances).
    """
    out = np.zeros((t.size, S, 3))
    if profile.hard_iron_trial_ut > 0:
        # The re-seated garment puts its cables and battery elsewhere relative to each sensor every trial.
        out += profile.hard_iron_trial_ut * rng.standard_normal((1, S, 3))
    if profile.hard_iron_rw_ut <= 0 or t.size < 2:
        return out
    dt = np.diff(t, prepend=t[0])
    dt[t <= t0] = 0.0
    k = profile.hard_iron_rw_ut * np.exp(0.6 * rng.standard_normal((1, S, 1)))
    steps = rng.standard_normal((t.size, S, 3)) * np.sqrt(dt)[:, None, None] * k
    return out + np.cumsum(steps, axis=0)
