"""Hardware profiles: every error source of a simulated sensor setup, as named, documented parameters.

Two profiles mirror the two CIP setups. Each is a frozen dataclass, so a variant is one
``dataclasses.replace(profile, knob=value)`` away; every field goes into the dataset provenance.
Units: rad, rad/s, m/s², µT, s, Hz unless a name says otherwise (``_deg``, ``_dps``, ``_g``).
The difficulty knobs that issue 8 tunes are: ``field`` (disturbance strength/extent, and how clean the
calibration spot is), ``hard_iron_trial_ut`` / ``hard_iron_rw_ut`` (garment-borne magnetometer errors),
``slip_*`` (loose garment), ``sta_*`` and ``wobble_g`` (soft tissue), ``gyr_bias_dps`` / ``gyr_bias_rw_dps``
(turn-on bias, bias random walk) and the noise densities. The motion side (walking turns, free-movement
band limit) lives in :mod:`imubench.data.synth.motion`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from imubench.data.synth.field import FieldProfile


@dataclass(frozen=True)
class HardwareProfile:
    """Sensor, mounting and environment parameters of one simulated dataset.

    Sampling: ``fs`` raw rate (Hz); ``clock_error`` relative std of the sensor clock rate; ``jitter_s`` std of
    the recorded time stamps around the true sampling instants; ``drop_rate`` probability that a packet
    (all sensors of one sample) starts a loss burst, of geometric length with mean ``drop_burst`` samples
    (capped at 30, the interpolation limit).

    Noise and biases (per axis): ``gyr_noise_dps_rthz`` / ``acc_noise_ug_rthz`` noise densities (white noise
    std = density·sqrt(fs/2)); ``mag_noise_ut`` white noise std; ``gyr_bias_dps`` turn-on bias std (new each
    trial); ``gyr_bias_rw_dps`` bias random walk (deg/s per sqrt(s)); ``acc_bias_g`` bias std.

    Deterministic errors of each device (drawn once per dataset, the same garment/sensor set is used by all
    subjects): ``scale`` std of scale-factor errors, ``misalignment`` std of cross-axis coupling (rad);
    ``hard_iron_ut`` / ``soft_iron`` magnetometer offsets and matrix errors. ``calib_residual`` is the
    fraction of every deterministic error (acc/gyr bias, scale, misalignment, hard/soft iron) left after
    the offline bias/scale calibration the pipeline applies (1 = no calibration; 0 = perfect).
    ``hard_iron_rw_ut`` random walk (µT/√s, strength log-normal per sensor and trial) of the hard-iron
    offset after the N-pose (electronics currents, warming): the calibration's offset no longer holds later.
    ``hard_iron_trial_ut`` std of a per-trial constant offset left by the offline calibration (garment-borne
    ferromagnetic parts sit differently each time the garment is put on).

    Ranges: ``gyr_range_dps``, ``acc_range_g``, ``mag_range_ut`` saturation limits.

    Mounting: ``mount_deg`` std of the rotation of each sensor away from its nominal placement (per trial
    when ``mount_per_trial`` — a loose garment re-seats every time it is put on — else per subject);
    ``mount_pos_m`` std of the position offset. ``slip_rw_deg`` slow random-walk slip of the garment
    (deg per sqrt(s)); ``slip_events_per_min`` and ``slip_event_deg`` sudden slips during a trial.

    Soft tissue: ``sta_rot_deg`` / ``sta_pos_m`` std of skin-motion rotation/displacement of the sensor
    relative to the bone (band-limited, scaled by how fast the segment moves); ``wobble_g`` peak
    acceleration (g) of the damped soft-tissue oscillation after a heel strike at the foot
    (smaller further up the body), ``wobble_hz`` its frequency.

    Pipeline: ``resample`` (raw rate → 60 Hz), ``gyro_bias_from_npose`` (remove the N-pose gyro mean),
    ``acc_norm_from_npose`` (divide acc by the N-pose magnitude, else by 9.80665), ``s2s`` = ``"trial"``
    (static N-pose calibration in every trial), ``"subject"`` (one fixed calibration per subject) or ``"true"``
    (the true sensor-to-segment rotation, no calibration: the ``ideal`` variant).
    """

    name: str
    fs: float
    clock_error: float = 0.0
    jitter_s: float = 0.0
    drop_rate: float = 0.0
    drop_burst: float = 1.0
    gyr_noise_dps_rthz: float = 0.0
    acc_noise_ug_rthz: float = 0.0
    mag_noise_ut: float = 0.0
    gyr_bias_dps: float = 0.0
    gyr_bias_rw_dps: float = 0.0
    acc_bias_g: float = 0.0
    scale: float = 0.0
    misalignment: float = 0.0
    hard_iron_ut: float = 0.0
    soft_iron: float = 0.0
    hard_iron_rw_ut: float = 0.0
    hard_iron_trial_ut: float = 0.0
    calib_residual: float = 0.0
    gyr_range_dps: float = 2000.0
    acc_range_g: float = 16.0
    mag_range_ut: float = 4800.0
    mount_deg: float = 0.0
    mount_pos_m: float = 0.0
    mount_per_trial: bool = False
    slip_rw_deg: float = 0.0
    slip_events_per_min: float = 0.0
    slip_event_deg: float = 0.0
    sta_rot_deg: float = 0.0
    sta_pos_m: float = 0.0
    wobble_g: float = 0.0
    wobble_hz: float = 18.0
    resample: bool = False
    gyro_bias_from_npose: bool = False
    acc_norm_from_npose: bool = False
    s2s: str = "subject"
    field: FieldProfile = field(default_factory=FieldProfile)

    def __post_init__(self) -> None:
        if self.fs <= 0:
            raise ValueError(f"profile {self.name!r}: fs must be positive, got {self.fs}")
        if self.s2s not in ("trial", "subject", "true"):
            raise ValueError(f"profile {self.name!r}: s2s must be 'trial', 'subject' or 'true', got {self.s2s!r}")
        if not 0.0 <= self.drop_rate < 0.5:
            raise ValueError(f"profile {self.name!r}: drop_rate must be in [0, 0.5), got {self.drop_rate}")

    def to_dict(self) -> dict[str, Any]:
        """All parameters as plain JSON-able values (for the dataset provenance)."""
        d = dataclasses.asdict(self)
        d["field"]["height_m"] = list(d["field"]["height_m"])
        d["field"]["near_distance_m"] = list(d["field"]["near_distance_m"])
        return d

    def noise_free(self) -> HardwareProfile:
        """The same sampling and pipeline with every sensor, mounting and field error off (a uniform Earth
        field). What is left is the pipeline's own cost: the static sensor-to-segment calibration from the
        subject's imperfect N-pose, the N-pose gyro-bias and magnitude normalisation and the raw-rate
        resampling, so readings are not exactly in the segment frame (see :meth:`ideal`)."""
        zero = {
            f.name: 0.0
            for f in dataclasses.fields(self)
            if f.type in ("float", float)
            and f.name not in ("fs", "wobble_hz", "gyr_range_dps", "acc_range_g", "mag_range_ut")
        }
        zero["drop_burst"] = 1.0
        return dataclasses.replace(
            self, name=self.name + "-noise-free", field=dataclasses.replace(self.field, n_room=0, n_near=0), **zero
        )

    def ideal(self) -> HardwareProfile:
        """Readings exactly in the segment frame: :meth:`noise_free`, sampled at the 60 Hz output rate (no
        resampling), with the true sensor-to-segment rotation instead of a static calibration and no N-pose
        gyro-bias or magnitude estimate. Only the motion is left (the lever arm of the sensor's position on
        the segment is physics, not an error, and stays). Gyro readings are the mean rate over each sample
        interval, so integrating them reproduces the reference to float32 precision."""
        base = self.noise_free()
        return dataclasses.replace(
            base,
            name=self.name + "-ideal",
            fs=60.0,
            resample=False,
            s2s="true",
            gyro_bias_from_npose=False,
            acc_norm_from_npose=False,
        )


#: Low-cost Ergowear garment: 9 InvenSense MPU9250 (gyro, acc) + AK8963 (mag) sensors, indoors.
#: Datasheet figures: gyro noise 0.01 °/s/√Hz, ZRO ±5 °/s (turn-on bias, removed by the N-pose mean);
#: accel noise 300 µg/√Hz, zero-g offset ±60 mg, sensitivity tolerance ±3 %, cross-axis ±2 %;
#: magnetometer resolution 0.6 µT, range ±4800 µT. Packets over the garment bus arrive at about 100 Hz with
#: jitter and losses. The fabric lets sensors sit differently each trial (``mount_deg`` 14°, tuned in issue 8
#: against the paper's classical-filter table) and slip during it; the room has
#: steel furniture and structures (the paper: "high presence of magnetic perturbations").
MPU9250_GARMENT = HardwareProfile(
    name="mpu9250-garment",
    fs=100.0,
    clock_error=1e-3,
    jitter_s=1e-3,
    drop_rate=0.004,
    drop_burst=3.0,
    gyr_noise_dps_rthz=0.01,
    acc_noise_ug_rthz=300.0,
    mag_noise_ut=0.6,
    gyr_bias_dps=3.0,
    gyr_bias_rw_dps=0.02,
    acc_bias_g=0.06,
    scale=0.03,
    misalignment=0.02,
    hard_iron_ut=25.0,
    soft_iron=0.06,
    # Issue 8: garment-borne magnetometer errors that the offline calibration (cip-format.md §2: offsets of
    # 5-50 µT) cannot remove: a per-trial residual offset of 4 µT (≈0.09 of the field; the garment's battery,
    # snaps and cables sit differently each time it is put on) and a random walk of 1.8 µT/√s after the
    # N-pose (≈10-15 µT per axis by the end of a 77 s trial, inside the 5-50 µT range of the offsets
    # themselves: load-dependent battery/radio currents and the electronics warming against the body).
    hard_iron_trial_ut=4.0,
    hard_iron_rw_ut=1.8,
    calib_residual=0.15,
    # Issue 8: 7 -> 14 deg. The garment re-seats each trial and its sensors twist about the limb; the static
    # N-pose s2s removes pitch/roll only, so the twist stays (the paper blames its Ergowear errors mostly on
    # these s2s offsets). 14 deg per axis is a 10-20 deg twist, what a loose sleeve allows.
    mount_deg=14.0,
    mount_pos_m=0.015,
    mount_per_trial=True,
    slip_rw_deg=0.35,
    slip_events_per_min=0.6,
    slip_event_deg=5.0,
    sta_rot_deg=2.0,
    sta_pos_m=0.006,
    wobble_g=0.6,
    resample=True,
    gyro_bias_from_npose=True,
    acc_norm_from_npose=True,
    s2s="trial",
    # Issue 8: the N-pose is done at the cleanest of 8 candidate spots (subjects calibrate in an open part of
    # the lab), while the workspace they reach or walk into keeps its desks, shelves and PCs.
    field=FieldProfile(n_room=14, room_moment_am2=6.0, extent_m=3.5, n_near=2, near_moment_am2=3.0, start_candidates=8),
)

#: High-end Xsens MTw Awinda: 17 factory-calibrated sensors at 60 Hz, outdoors, strapped tight.
#: Datasheet figures: gyro noise 0.01 °/s/√Hz, in-run bias stability 10 °/h; accel noise 200 µg/√Hz;
#: magnetometer noise about 0.2 mGauss/√Hz (≈0.02 µT); factory calibration leaves small residual errors.
#: Straps hold each sensor at a fixed pose per subject; outdoors the field is near uniform, with a few
#: objects along the walking circuit (benches, poles, parked cars) as the only disturbances.
MTW_AWINDA = HardwareProfile(
    name="xsens-mtw",
    fs=60.0,
    drop_rate=0.0005,
    drop_burst=2.0,
    gyr_noise_dps_rthz=0.01,
    acc_noise_ug_rthz=200.0,
    mag_noise_ut=0.05,
    # Issue 8: 0.2 -> 0.25 °/s turn-on bias (switch-on repeatability of this MEMS gyro class is 0.2-0.5 °/s;
    # the MTw pipeline removes no gyro bias, so it stays in every trial and drives the pure integration).
    gyr_bias_dps=0.25,
    gyr_bias_rw_dps=0.0004,
    acc_bias_g=0.005,
    scale=0.003,
    misalignment=0.002,
    hard_iron_ut=0.5,
    soft_iron=0.005,
    calib_residual=1.0,
    mount_deg=3.0,
    mount_pos_m=0.01,
    mount_per_trial=False,
    sta_rot_deg=0.7,
    sta_pos_m=0.003,
    wobble_g=1.5,
    resample=False,
    gyro_bias_from_npose=False,
    acc_norm_from_npose=False,
    s2s="subject",
    field=FieldProfile(
        n_room=10, room_moment_am2=15.0, extent_m=15.0, height_m=(0.2, 1.5), moment_spread=0.6, source_radius_m=0.3
    ),
)

PROFILES: dict[str, HardwareProfile] = {"synth-ergowear": MPU9250_GARMENT, "synth-mtwawinda": MTW_AWINDA}
