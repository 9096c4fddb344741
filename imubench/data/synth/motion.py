"""Human-like motion for every trial type, as smooth joint-angle channels.

A motion is a set of control points (knots) of all channels (root position and angles, then joint
angles, see :class:`~imubench.data.synth.body.SkeletonModel`) on a uniform grid of :data:`KNOT_RATE` Hz,
evaluated with a cubic B-spline (continuous acceleration). Every trial starts with 5 s of N-pose with
slight postural sway, then blends (C2) into the trial type's movement:

- ``calibration``: a series of held static poses (T-pose, front pose, N-pose ...);
- ``task``: daily-activity episodes (reaching, lifting from the floor, bending, turning);
- ``circuit``: walking along a path with turns and pauses (the pelvis translates and changes heading);
- ``sequence``: a fixed series of single-joint movements through each joint's range;
- ``random``: free wide-range motion of every joint while standing in place (a foot always planted, one
  leg lifted now and then);
- ``validation``: short task-like recordings (Ergowear only).

Joint angles are kept inside anatomical ranges by a smooth (C2) soft clip. Subjects differ in
:class:`Style` (tempo, amplitude, posture, gait).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from imubench.data.synth import bspline
from imubench.data.synth.body import ROOT_CHANNELS, Body, npose_channels

Array = NDArray[np.float64]

#: Knot rate (Hz) of the motion splines; motion content stays below about 5 Hz.
KNOT_RATE = 20.0
#: Length (s) of the static N-pose that starts every trial.
NPOSE_SECONDS = 5.0
#: Length (s) of the C2 blend from the N-pose into the trial's movement.
BLEND_SECONDS = 1.0

#: Walking turns (circuit): duration per 90° of heading change (s, before the subject's tempo), walking speed
#: at the apex of a turn (m/s) and the time to slow down before / speed up after it (s). Gait studies of
#: 90-180° turns report 2-3 steps per 90°, ~0.5 m/s turning speed and 60-90 °/s peak turn rate.
TURN_SECONDS_PER_90 = (2.0, 3.0)
TURN_SPEED = 0.5
TURN_BRAKE_SECONDS = 1.0

#: Walking (circuit): lateral pelvis (centre of mass) sway towards the stance leg (m at the reference height,
#: ± about mid-stance), pelvic obliquity (deg, ±) and the fraction of the sway the legs lean into (1: the
#: feet stay on their line instead of sliding sideways with the pelvis). Gait studies report ±2-3 cm of CoM
#: sway, but in this kinematic model (no planted foot, shank swing dominated by the knee) any frontal-plane
#: motion at the stride frequency correlates with the shank's sagittal swing: ±2 cm raises the shank's DC
#: specific-force error along its vertical to ~5 mrad (test_synth_physics caps it at 4). ±0.5 cm keeps every
#: segment within ~2-3 mrad.
GAIT_SWAY = 0.005
GAIT_OBLIQUITY = 4.0
GAIT_LEAN = 1.0

#: Band limit (Hz) of the free "random" movement (wide, fast movement of every joint).
RANDOM_CUTOFF_HZ = 0.9
#: Random trials: the subject stands in place. Pelvis sway over the feet (m at the reference height, std of
#: each horizontal axis), the lifted-leg episodes (s, one leg at a time) and the double-support time between
#: them (s), and the weight shift over the stance foot while a leg is lifted (fraction of the hip half-width).
RANDOM_SWAY = 0.04
RANDOM_LIFT_SECONDS = (2.0, 5.0)
RANDOM_STANCE_SECONDS = (2.0, 6.0)
RANDOM_WEIGHT_SHIFT = 1.0

SEQUENCE_TYPES = ("calibration", "task", "circuit", "sequence", "random", "validation")


@dataclass(frozen=True)
class Style:
    """Per-subject movement style (drawn once per subject).

    ``tempo`` scales movement speed (>1 faster), ``amplitude`` scales ranges of motion, ``posture`` holds
    per-channel neutral offsets (deg), ``cadence`` is the stride frequency (Hz), ``speed`` walking speed (m/s).
    """

    tempo: float
    amplitude: float
    cadence: float
    speed: float
    posture: Array

    @staticmethod
    def draw(rng: np.random.Generator, n_channels: int) -> Style:
        posture = rng.normal(0.0, 3.0, n_channels)
        posture[: len(ROOT_CHANNELS)] = 0.0
        return Style(
            tempo=float(np.clip(rng.normal(1.0, 0.12), 0.75, 1.3)),
            amplitude=float(np.clip(rng.normal(1.0, 0.12), 0.75, 1.3)),
            cadence=float(np.clip(rng.normal(0.92, 0.06), 0.78, 1.05)),
            speed=float(np.clip(rng.normal(1.25, 0.12), 0.95, 1.55)),
            posture=posture,
        )


@dataclass
class Motion:
    """Knots ``(K, C)`` at ``1 / spacing`` Hz covering ``duration`` s, plus foot/hand impact events.

    ``impacts`` are ``(time s, segment index, strength 0..1)`` rows; the sensor model turns them into
    soft-tissue wobble.
    """

    knots: Array
    spacing: float
    duration: float
    impacts: Array = field(default_factory=lambda: np.zeros((0, 3)))

    def channels(self, t: Array) -> Array:
        """Channel values ``(len(t), C)`` at times ``t`` (s from the trial start)."""
        return bspline.evaluate(self.knots, self.spacing, t)


class _Ch:
    """Name → column lookup over a body's channels."""

    def __init__(self, body: Body):
        self.names = body.model.channel_names()
        self.idx = {n: i for i, n in enumerate(self.names)}
        dofs = body.model.dofs()
        off = len(ROOT_CHANNELS)
        self.lo = np.full(len(self.names), -np.inf)
        self.hi = np.full(len(self.names), np.inf)
        self.lo[off:] = [d.lo for d in dofs]
        self.hi[off:] = [d.hi for d in dofs]

    def has(self, name: str) -> bool:
        return name in self.idx

    def cols(self, pattern: str) -> list[int]:
        """Columns whose name contains ``pattern`` (e.g. ``'upper_arm.flex'``)."""
        return [i for n, i in self.idx.items() if pattern in n]


def soft_clip(x: Array, lo: Array, hi: Array, frac: float = 0.1) -> Array:
    """Keep ``x`` inside ``[lo, hi]`` (broadcast over the last axis) with a C2 tanh knee near each limit."""
    m = np.where(np.isfinite(hi - lo), (hi - lo) * frac, 1.0)
    top, bot = hi - m, lo + m
    y = np.where(x > top, top + m * np.tanh((x - top) / m), x)
    return np.where(y < bot, bot - m * np.tanh((bot - y) / m), y)


def _ramp(t: Array, t0: float, t1: float) -> Array:
    return bspline.smoothstep((t - t0) / max(t1 - t0, 1e-6))


def _calibration(ch: _Ch, t: Array, rng: np.random.Generator, st: Style, neutral: Array) -> Array:
    poses = []
    tpose = neutral.copy()
    for c in ch.cols("upper_arm.down") + ch.cols("forearm.elbow"):
        tpose[c] = 0.0
    front = neutral.copy()
    for c in ch.cols("upper_arm.flex"):
        front[c] = 90.0
    for c in ch.cols("forearm.elbow"):
        front[c] = 0.0
    poses = [tpose, front, neutral]
    out = np.repeat(neutral[None], t.size, axis=0)
    tk, cur, k = 0.0, neutral, 0
    while tk < t[-1]:
        nxt = poses[k % len(poses)] + rng.normal(0, 2.0, neutral.size) * (np.arange(neutral.size) >= 6)
        move, hold = rng.uniform(1.0, 1.6) / st.tempo, rng.uniform(3.0, 5.0)
        w = _ramp(t, tk, tk + move)[:, None]
        sel = t >= tk
        out[sel] = (cur + (nxt - cur) * w)[sel]
        tk, cur, k = tk + move + hold, nxt, k + 1
    return out


_TASKS = ("reach_front", "reach_side", "reach_high", "lift", "bend", "turn", "wipe")


def _task(ch: _Ch, t: Array, rng: np.random.Generator, st: Style, neutral: Array, body: Body) -> Array:
    out = np.repeat(neutral[None], t.size, axis=0)
    amp = st.amplitude
    tk = 0.0
    heading = neutral[ch.idx["root.heading"]]
    pos = neutral[:2].copy()
    base = neutral.copy()
    while tk < t[-1]:
        kind = _TASKS[rng.integers(len(_TASKS))]
        target = base.copy()
        side = rng.choice(["right", "left", "both"])
        arms = ["right", "left"] if side == "both" else [side]
        dur_in = rng.uniform(0.8, 1.6) / st.tempo
        hold = rng.uniform(0.3, 1.5)
        dur_out = rng.uniform(0.8, 1.6) / st.tempo
        if kind in ("reach_front", "reach_high", "wipe"):
            for a in arms:
                flex = rng.uniform(120, 160) if kind == "reach_high" else rng.uniform(60, 100)
                target[ch.idx[f"{a}_upper_arm.flex"]] = amp * flex
                target[ch.idx[f"{a}_upper_arm.down"]] = rng.uniform(40, 90)
                target[ch.idx[f"{a}_forearm.elbow"]] = rng.uniform(5, 60)
                target[ch.idx[f"{a}_forearm.pron"]] = rng.uniform(-40, 40)
                target[ch.idx[f"{a}_hand.wflex"]] = rng.uniform(-30, 30)
            target[ch.cols(".flex")[0]] += rng.uniform(0, 25)  # trunk leans into the reach
        elif kind == "reach_side":
            for a in arms:
                target[ch.idx[f"{a}_upper_arm.down"]] = amp * rng.uniform(-10, 50)
                target[ch.idx[f"{a}_upper_arm.flex"]] = rng.uniform(-10, 40)
                target[ch.idx[f"{a}_forearm.elbow"]] = rng.uniform(0, 40)
            target[ch.cols(".lat")[0]] += rng.uniform(-20, 20)
        elif kind in ("lift", "bend"):
            spine = ch.cols(".flex")[0]
            target[spine] = amp * rng.uniform(40, 75)
            target[ch.cols(".lat")[0]] += rng.uniform(-15, 15) if kind == "lift" else rng.uniform(-30, 30)
            target[ch.cols(".twist")[0]] += rng.uniform(-20, 20)
            for a in ["right", "left"]:
                target[ch.idx[f"{a}_upper_arm.flex"]] = rng.uniform(30, 80)
                target[ch.idx[f"{a}_forearm.elbow"]] = rng.uniform(5, 50)
            if ch.has("right_lower_leg.knee") and kind == "lift":
                knee = rng.uniform(40, 100)
                for a in ["right", "left"]:
                    target[ch.idx[f"{a}_upper_leg.flex"]] = 0.7 * knee
                    target[ch.idx[f"{a}_lower_leg.knee"]] = knee
                    target[ch.idx[f"{a}_foot.dorsi"]] = -0.3 * knee
                target[ch.idx["root.z"]] -= 0.45 * body.scale * (1 - np.cos(np.deg2rad(knee)))
                target[spine] *= 0.6
        else:  # turn and take a step or two
            heading += rng.choice([-1, 1]) * rng.uniform(30, 120)
            step = rng.uniform(0.0, 0.6)
            pos = pos + step * np.array([np.cos(np.deg2rad(heading)), np.sin(np.deg2rad(heading))])
            base = base.copy()
            base[ch.idx["root.heading"]] = heading
            base[:2] = pos
            target = base.copy()
            hold = 0.0
        w_in = _ramp(t, tk, tk + dur_in)[:, None]
        w_out = _ramp(t, tk + dur_in + hold, tk + dur_in + hold + dur_out)[:, None]
        start = out[np.searchsorted(t, tk, side="left").clip(0, t.size - 1)]
        seg = start + (target - start) * w_in
        if kind == "wipe":
            f = rng.uniform(0.8, 1.6) * st.tempo
            osc = np.sin(2 * np.pi * f * np.clip(t - tk, 0, None)) * (w_in[:, 0] * (1 - w_out[:, 0]))
            for a in arms:
                seg[:, ch.idx[f"{a}_upper_arm.down"]] += 15 * osc
                seg[:, ch.idx[f"{a}_forearm.elbow"]] += 20 * osc
        seg = seg + (base - target) * w_out
        sel = t >= tk
        out[sel] = seg[sel]
        tk += dur_in + hold + dur_out + rng.uniform(0.0, 0.8)
    return out


def _circuit(
    ch: _Ch,
    t: Array,
    rng: np.random.Generator,
    st: Style,
    neutral: Array,
    body: Body,
    impacts: list[tuple[float, int, float]],
    seg_index: dict[str, int],
) -> Array:
    n = t.size
    dt = 1.0 / KNOT_RATE
    # Speed profile: walking with occasional pauses (smooth ramps), and a heading with turns.
    speed = np.full(n, st.speed * rng.uniform(0.9, 1.1))
    heading = np.full(n, neutral[ch.idx["root.heading"]])
    tk = rng.uniform(2.0, 5.0)
    while tk < t[-1]:
        if rng.random() < 0.2:
            pause = rng.uniform(1.0, 2.5)
            speed *= 1 - _ramp(t, tk, tk + 0.8) * (1 - _ramp(t, tk + 0.8 + pause, tk + 1.6 + pause))
            tk += pause + 1.6
        turn = rng.choice([-1, 1]) * rng.choice([90.0, 90.0, 180.0, 45.0])
        # People turn over several steps: about TURN_SECONDS_PER_90 s per 90° (peak rate ~60-90 °/s with the
        # smoothstep), and slow down to about TURN_SPEED around the turn (gait studies of 90-180° turns).
        dur = abs(turn) / 90.0 * rng.uniform(*TURN_SECONDS_PER_90) / st.tempo
        heading = heading + turn * _ramp(t, tk, tk + dur)
        slow = _ramp(t, tk - TURN_BRAKE_SECONDS, tk) * (1 - _ramp(t, tk + dur, tk + dur + TURN_BRAKE_SECONDS))
        speed *= 1 - slow * max(0.0, 1.0 - TURN_SPEED / st.speed)
        tk += dur + rng.uniform(3.0, 8.0)
    speed = speed * (t > 0)  # still during the N-pose and the blend into walking
    a = np.clip(speed / st.speed, 0, 1)  # gait amplitude follows speed
    freq = st.cadence * (0.6 + 0.4 * a)
    phase = 2 * np.pi * np.cumsum(freq * (t > 0)) * dt + rng.uniform(0, 2 * np.pi)
    h = np.deg2rad(heading)
    xy = np.cumsum(speed[:, None] * np.stack([np.cos(h), np.sin(h)], -1), axis=0) * dt
    out = np.repeat(neutral[None], n, axis=0)
    # One gait phase drives every gait channel. ``phase`` = π/2 is the right heel strike (right hip most
    # flexed); the right leg is in stance over [π/2, 3π/2] with mid-stance at π (right hip passing neutral),
    # the left leg at mid-stance at 0 (mod 2π). Arms swing in antiphase to the ipsilateral leg (sin(phase)).
    # The frontal-plane motion follows the stance leg, a quarter cycle away from the arm swing (cos(phase)):
    # - the pelvis (centre of mass) shifts towards the stance leg, peaking at its mid-stance (GAIT_SWAY m,
    #   one side-to-side cycle per stride);
    # - the pelvis drops on the swing side (obliquity, GAIT_OBLIQUITY deg), compensated by lateral trunk
    #   flexion (the thorax stays about level) and by hip ab/adduction (legs stay about plumb).
    # With the sway in phase with the sagittal arm swing instead, each arm's specific force gets a DC part
    # along the segment's vertical axis (Mahony's integral term turns it into heading drift).
    lateral = np.cos(phase)  # +1 at left mid-stance (pelvis to the left, +y), -1 at right mid-stance
    sway = GAIT_SWAY * body.scale * a * lateral
    out[:, 0:2] = neutral[:2] + xy + sway[:, None] * np.stack([-np.sin(h), np.cos(h)], -1)
    out[:, ch.idx["root.heading"]] = heading + 5 * a * np.sin(phase)
    out[:, ch.idx["root.z"]] += 0.022 * a * np.cos(2 * phase) - 0.02 * a
    out[:, ch.idx["root.pitch"]] += 3 * a + 2 * a * np.sin(2 * phase)
    if ch.has("right_upper_leg.abd"):
        # hip to ankle (m): the legs lean into the sway (hip ab/adduction) so the feet keep their line
        off = body.offsets
        leg = float(np.linalg.norm(off[seg_index["right_lower_leg"]]) + np.linalg.norm(off[seg_index["right_foot"]]))
    obliquity = lateral  # roll > 0 lifts the left side: the right (swing) side drops at left mid-stance
    out[:, ch.idx["root.roll"]] += GAIT_OBLIQUITY * a * obliquity
    # Pelvic obliquity is compensated by lateral trunk flexion, so the thorax, head and arms stay
    # about level (thorax roll in gait is only ±1-2°): the spine bends against the pelvis roll; and by hip
    # ab/adduction, so the legs stay about plumb (below).
    out[:, ch.cols(".lat")[0]] -= 0.875 * GAIT_OBLIQUITY * a * obliquity
    spine = ch.cols(".twist")[0]
    out[:, spine] -= 6 * a * np.sin(phase)
    for side, ph in (("right", phase), ("left", phase + np.pi)):
        out[:, ch.idx[f"{side}_upper_arm.flex"]] += -20 * st.amplitude * a * np.sin(ph)
        out[:, ch.idx[f"{side}_forearm.elbow"]] += 15 * a + 8 * a * np.sin(ph - 0.4)
        if ch.has(f"{side}_lower_leg.knee"):
            out[:, ch.idx[f"{side}_upper_leg.flex"]] += 8 * a + 24 * a * np.sin(ph)
            out[:, ch.idx[f"{side}_lower_leg.knee"]] += a * (27 * (1 - np.cos(ph + 0.7)) + 4 * (1 - np.cos(2 * ph)))
            out[:, ch.idx[f"{side}_foot.dorsi"]] += 10 * a * np.sin(ph - 0.6)
        if ch.has(f"{side}_upper_leg.abd"):
            # Hip ab/adduction mirrors the pelvic obliquity (adduction on the side that is up), so the legs
            # stay about plumb in the frontal plane while the pelvis rolls over them. Without it the whole
            # leg rolls with the pelvis about the pelvis centre: the feet swing ±6 cm sideways every stride
            # and each shank/foot tilts sideways in step with its sagittal swing, a correlation that gives
            # its specific force a DC part along the segment's vertical axis (issue 8 follow-up: Mahony heading drift).
            # On top, the legs lean into the lateral pelvis sway (GAIT_LEAN), so the feet do not slide sideways.
            out[:, ch.idx[f"{side}_upper_leg.abd"]] += (1 if side == "right" else -1) * (
                GAIT_OBLIQUITY * a * obliquity + GAIT_LEAN * np.rad2deg(sway / leg)
            )
        # Heel strike when the hip is most flexed (phase = π/2 mod 2π): a shock through the leg and trunk.
        strikes = np.flatnonzero(np.diff(np.floor((ph - np.pi / 2) / (2 * np.pi))) > 0)
        for k in strikes:
            if a[k] > 0.3:
                for name in (f"{side}_foot", f"{side}_lower_leg", f"{side}_upper_leg", "pelvis"):
                    if name in seg_index:
                        impacts.append((float(t[k]), seg_index[name], float(a[k])))
    return out


def _sequence(ch: _Ch, t: Array, rng: np.random.Generator, st: Style, neutral: Array) -> Array:
    out = np.repeat(neutral[None], t.size, axis=0)
    off = len(ROOT_CHANNELS)
    order = list(range(off, len(ch.names)))  # a fixed order: every joint DOF in segment order
    tk, k = 0.0, 0
    while tk < t[-1]:
        c = order[k % len(order)]
        period = 2.4 / st.tempo
        up = 0.75 * st.amplitude * (ch.hi[c] - neutral[c])
        dn = 0.75 * st.amplitude * (ch.lo[c] - neutral[c])
        s = np.sin(2 * np.pi * (t - tk) / period)
        active = (t >= tk) & (t <= tk + 2 * period)
        out[active, c] += np.where(s > 0, up * s, -dn * s)[active]
        tk += 2 * period + 0.6
        k += 1
    return out


def _random(
    ch: _Ch, t: Array, rng: np.random.Generator, st: Style, neutral: Array, body: Body, seg_index: dict[str, int]
) -> Array:
    n = t.size
    rate = KNOT_RATE
    off = len(ROOT_CHANNELS)
    cut = RANDOM_CUTOFF_HZ * st.tempo
    noise = bspline.lowpass_noise(rng, n, len(ch.names), rate, cut)
    half = np.zeros(len(ch.names))
    centre = np.zeros(len(ch.names))
    half[off:] = (ch.hi[off:] - ch.lo[off:]) / 2
    centre[off:] = (ch.hi[off:] + ch.lo[off:]) / 2
    out = np.repeat(neutral[None], n, axis=0)
    # Joints wander over a wide part of their range around a point between neutral and mid-range.
    mid = 0.5 * (neutral + centre)
    out[:, off:] = mid[off:] + 0.55 * st.amplitude * half[off:] * noise[:, off:]
    for c in ch.cols("lower_leg.knee") + ch.cols("upper_leg.flex"):
        out[:, c] = neutral[c] + 0.3 * half[c] * (noise[:, c] + 1.0).clip(0, None)
    slow = bspline.lowpass_noise(rng, n, 3, rate, 0.15)
    out[:, ch.idx["root.heading"]] = neutral[ch.idx["root.heading"]] + 70 * slow[:, 0]
    h = np.deg2rad(out[:, ch.idx["root.heading"]])
    fwd, left = np.stack([np.cos(h), np.sin(h)], -1), np.stack([-np.sin(h), np.cos(h)], -1)
    # The subject stands in place: the pelvis only sways over the feet (RANDOM_SWAY m) instead of gliding
    # around while the legs hang free. Heading changes are turns on the spot (the planted feet pivot).
    dx = RANDOM_SWAY * body.scale * slow[:, 1]
    dy = RANDOM_SWAY * body.scale * slow[:, 2]
    out[:, ch.idx["root.pitch"]] += 5 * noise[:, ch.idx["root.pitch"]]
    out[:, ch.idx["root.roll"]] += 4 * noise[:, ch.idx["root.roll"]]
    if ch.has("right_lower_leg.knee"):
        dy = _random_legs(ch, t, rng, st, neutral, body, seg_index, out, noise, half, dx, dy)
    out[:, 0:2] = neutral[:2] + dx[:, None] * fwd + dy[:, None] * left
    return out


def _random_legs(
    ch: _Ch,
    t: Array,
    rng: np.random.Generator,
    st: Style,
    neutral: Array,
    body: Body,
    seg_index: dict[str, int],
    out: Array,
    noise: Array,
    half: Array,
    dx: Array,
    dy: Array,
) -> Array:
    """Legs of a standing subject in a "random" trial (in place, on ``out``); returns the pelvis's lateral offset.

    ``dx``/``dy`` are the pelvis sway (m) forward / to the left in its heading frame; the returned lateral
    offset adds the weight shifts over the stance foot.

    Most of the time both feet are planted: the legs bend together (a shallow squat, the pelvis drops by the
    leg geometry) and lean under the pelvis sway and tilt so the ankles stay over their floor spots and the
    feet stay flat. Now and then one leg is lifted for a few seconds and moves freely over a wide range
    while the pelvis shifts its weight over the stance foot. Both legs swinging freely at once with the
    pelvis held at standing height (feet floating in the air) would not be a standing subject.
    """
    off = body.offsets
    L1 = float(np.linalg.norm(off[seg_index["right_lower_leg"]]))
    L2 = float(np.linalg.norm(off[seg_index["right_foot"]]))
    hip_w = float(abs(off[seg_index["right_upper_leg"], 1]))
    n = t.size
    # Lift episodes: one leg at a time, RANDOM_LIFT_SECONDS long, separated by double-support periods.
    free = {"right": np.zeros(n), "left": np.zeros(n)}
    tk = rng.uniform(1.0, 4.0)
    while tk < t[-1]:
        side = "right" if rng.random() < 0.5 else "left"
        dur = rng.uniform(*RANDOM_LIFT_SECONDS) / st.tempo
        ramp = 0.6 / st.tempo
        free[side] = np.maximum(free[side], _ramp(t, tk, tk + ramp) * (1 - _ramp(t, tk + dur, tk + dur + ramp)))
        tk += dur + 2 * ramp + rng.uniform(*RANDOM_STANCE_SECONDS)
    lifted = np.maximum(free["right"], free["left"])
    # Weight shift over the stance foot (pelvis-frame lateral, +y = left) while a leg is lifted.
    shift = RANDOM_WEIGHT_SHIFT * hip_w * (free["right"] - free["left"])
    dy = dy + shift
    # Shared squat (knee bend, deg) while both feet are down: hip over ankle, feet flat.
    kc = ch.idx["right_lower_leg.knee"]
    squat = 0.3 * half[kc] * (noise[:, kc] + 1.0).clip(0, None) * (1 - lifted)
    kap = np.deg2rad(squat)
    # two-link leg, ankle under the hip: L1 sin(phi) = L2 sin(kap - phi)
    phi = np.arctan2(L2 * np.sin(kap), L1 + L2 * np.cos(kap))
    drop = (L1 + L2) - (L1 * np.cos(phi) + L2 * np.cos(kap - phi))
    out[:, ch.idx["root.z"]] = neutral[ch.idx["root.z"]] - drop
    pitch = out[:, ch.idx["root.pitch"]] - neutral[ch.idx["root.pitch"]]
    roll = out[:, ch.idx["root.roll"]] - neutral[ch.idx["root.roll"]]
    height = L1 * np.cos(phi) + L2 * np.cos(kap - phi)
    for side, sgn in (("right", 1.0), ("left", -1.0)):
        w = free[side]
        fl, ab, ro = (ch.idx[f"{side}_upper_leg.{k}"] for k in ("flex", "abd", "rot"))
        kn, do, iv = ch.idx[f"{side}_lower_leg.knee"], ch.idx[f"{side}_foot.dorsi"], ch.idx[f"{side}_foot.inv"]
        # planted: the thigh's global tilt is phi forward minus the lean under the pelvis offset; the hip
        # angles take out the pelvis pitch / roll so the leg keeps that tilt.
        lean_x = np.rad2deg(np.arctan2(dx, height))
        lean_y = np.rad2deg(np.arctan2(dy, height))
        st_flex = neutral[fl] + np.rad2deg(phi) + pitch - lean_x
        st_abd = neutral[ab] + sgn * (roll + lean_y)
        st_knee = neutral[kn] + squat
        st_dorsi = neutral[do] + np.rad2deg(kap - phi) + lean_x
        st_inv = neutral[iv] + sgn * lean_y
        st_rot = neutral[ro] + 0.0 * t
        # lifted: free wide-range motion (hip flexed, knee bent) on top of the planted pose
        fr = out[:, [fl, ab, ro, kn, do, iv]]  # the free wide-range channels drawn in _random
        fr_flex = st_flex + 0.25 * half[fl] * (noise[:, fl] + 1.2).clip(0, None)
        fr_knee = st_knee + 0.35 * half[kn] * (noise[:, kn] + 1.2).clip(0, None)
        planted = np.stack([st_flex, st_abd, st_rot, st_knee, st_dorsi, st_inv], -1)
        lifted_pose = np.stack(
            [fr_flex, st_abd + 0.5 * (fr[:, 1] - neutral[ab]), fr[:, 2], fr_knee, fr[:, 4], fr[:, 5]], -1
        )
        out[:, [fl, ab, ro, kn, do, iv]] = planted + w[:, None] * (lifted_pose - planted)
    return dy


def generate_motion(
    body: Body,
    sequence: str,
    duration: float,
    rng: np.random.Generator,
    style: Style,
    start_xy: tuple[float, float] = (0.0, 0.0),
    start_heading: float = 0.0,
) -> Motion:
    """Motion of one trial: :data:`NPOSE_SECONDS` of N-pose, then ``duration`` s of ``sequence`` movement.

    ``start_xy`` (m) and ``start_heading`` (deg, about world z from north) place the subject in the room.
    """
    if sequence not in SEQUENCE_TYPES:
        raise ValueError(f"unknown trial type {sequence!r}; expected one of {SEQUENCE_TYPES}")
    if duration <= 0:
        raise ValueError(f"trial duration must be positive, got {duration} s")
    ch = _Ch(body)
    spacing = 1.0 / KNOT_RATE
    total = NPOSE_SECONDS + duration
    n = int(np.ceil(total / spacing)) + 1
    t = np.arange(n) * spacing
    neutral = npose_channels(body.model)
    neutral[2] = body.offsets[0, 2]
    neutral[:2] = start_xy
    neutral[ch.idx["root.heading"]] = start_heading
    # The subject's own N-pose: style posture plus a small per-trial deviation from the ideal pose.
    npose = neutral + style.posture + rng.normal(0, 1.5, neutral.size) * (np.arange(neutral.size) >= 6)
    seg_index = {s: i for i, s in enumerate(body.model.segments)}
    impacts: list[tuple[float, int, float]] = []
    tm = t - NPOSE_SECONDS - BLEND_SECONDS
    tm_pos = np.clip(tm, 0.0, None)
    if sequence == "calibration":
        moving = _calibration(ch, tm_pos, rng, style, npose)
    elif sequence in ("task", "validation"):
        moving = _task(ch, tm_pos, rng, style, npose, body)
    elif sequence == "circuit":
        moving = _circuit(ch, tm_pos, rng, style, npose, body, impacts, seg_index)
    elif sequence == "sequence":
        moving = _sequence(ch, tm_pos, rng, style, npose)
    else:
        moving = _random(ch, tm_pos, rng, style, npose, body, seg_index)
    # Low-amplitude postural sway and tremor-free "liveliness" on every angle.
    sway = bspline.lowpass_noise(rng, n, neutral.size, KNOT_RATE, 0.5)
    sway[:, :3] *= 0.003
    sway[:, 3:] *= 0.4
    w = _ramp(t, NPOSE_SECONDS, NPOSE_SECONDS + BLEND_SECONDS)[:, None]
    knots = npose + w * (moving - npose) + sway * (1 + 4 * w * (sequence != "calibration"))
    knots[:, 6:] = soft_clip(knots[:, 6:], ch.lo[6:], ch.hi[6:])
    imp = np.array(impacts, dtype=np.float64).reshape(-1, 3)
    if imp.size:
        imp[:, 0] += NPOSE_SECONDS + BLEND_SECONDS
    return Motion(knots=knots, spacing=spacing, duration=total, impacts=imp)
