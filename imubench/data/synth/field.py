"""Magnetic field models: the Earth field plus magnetic dipoles (furniture, structures, vehicles).

The field of a dipole of moment ``m`` (A·m²) at offset ``r`` (m) is ``µ0/4π · (3 r̂ (r̂·m) − m) / |r|³``; with
µ0/4π = 0.1 µT·m³/(A·m²). A source radius softens the 1/r³ singularity (real objects are not points).
Fields are in µT in the NWU world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

MU0_4PI_UT = 0.1  # µ0/4π in µT·m³/(A·m²)


@dataclass(frozen=True)
class FieldProfile:
    """Where magnetic disturbances are and how strong they are (the main magnetometer difficulty knob).

    - ``earth_ut`` / ``inclination_deg``: undisturbed field (Braga, Portugal: about 44 µT, dip about 53°).
    - ``n_room``: dipoles fixed in the environment (furniture, radiators, steel in walls and floor), placed
      uniformly over ``±extent_m`` horizontally and ``height_m`` vertically; moments log-normal with median
      ``room_moment_am2`` and log-spread ``moment_spread``.
    - ``n_near``: objects close to the subject's workspace in each trial (desk, shelf, tools) at
      ``near_distance_m`` in front of the start position, median moment ``near_moment_am2``.
    - ``source_radius_m``: softening radius of every source.
    - ``start_candidates``: the N-pose/calibration spot of a trial is the magnetically cleanest of this many
      random candidate spots (experimenters calibrate in an open area, away from furniture); 1 = any spot.
    """

    earth_ut: float = 44.0
    inclination_deg: float = 53.0
    n_room: int = 0
    room_moment_am2: float = 0.0
    moment_spread: float = 0.8
    extent_m: float = 4.0
    height_m: tuple[float, float] = (-0.3, 2.5)
    n_near: int = 0
    near_moment_am2: float = 0.0
    near_distance_m: tuple[float, float] = (0.35, 0.9)
    source_radius_m: float = 0.08
    start_candidates: int = 1


@dataclass(frozen=True)
class MagneticField:
    """Earth field (µT, NWU) plus dipoles at ``positions`` ``(D, 3)`` m with ``moments`` ``(D, 3)`` A·m²."""

    earth: Array
    positions: Array
    moments: Array
    radius: float = 0.08

    def at(self, p: Array) -> Array:
        """Field (µT, NWU world) at points ``p`` ``(..., 3)`` m."""
        p = np.asarray(p, dtype=np.float64)
        b = np.broadcast_to(self.earth, p.shape).copy()
        if self.positions.shape[0] == 0:
            return b
        # All dipoles at once: r is (..., D, 3).
        r = p[..., None, :] - self.positions
        d2 = np.einsum("...i,...i->...", r, r)[..., None] + self.radius**2
        rm = np.einsum("...i,...i->...", r, self.moments)[..., None]
        contrib = (3.0 * r * rm / d2 - self.moments) / (d2 * np.sqrt(d2))
        return b + MU0_4PI_UT * contrib.sum(axis=-2)

    def with_sources(self, positions: Array, moments: Array) -> MagneticField:
        """A copy with extra dipoles (e.g. a trial's nearby objects)."""
        return MagneticField(
            earth=self.earth,
            positions=np.concatenate([self.positions, np.reshape(positions, (-1, 3))]),
            moments=np.concatenate([self.moments, np.reshape(moments, (-1, 3))]),
            radius=self.radius,
        )


def earth_field(profile: FieldProfile) -> Array:
    """The undisturbed field vector (µT) in NWU: pointing north and down by the inclination."""
    inc = np.deg2rad(profile.inclination_deg)
    return profile.earth_ut * np.array([np.cos(inc), 0.0, -np.sin(inc)])


def _moments(rng: np.random.Generator, n: int, median: float, spread: float) -> Array:
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d * (median * np.exp(spread * rng.standard_normal((n, 1))))


def room_field(profile: FieldProfile, rng: np.random.Generator) -> MagneticField:
    """The environment's field: Earth plus ``n_room`` fixed dipoles (one draw per dataset)."""
    n = profile.n_room if profile.room_moment_am2 > 0 else 0
    pos = np.column_stack([
        rng.uniform(-profile.extent_m, profile.extent_m, (n, 2)),
        rng.uniform(*profile.height_m, n),
    ])
    return MagneticField(earth_field(profile), pos.reshape(n, 3), _moments(rng, n, profile.room_moment_am2,
                         profile.moment_spread), profile.source_radius_m)


def near_sources(profile: FieldProfile, rng: np.random.Generator, xy: tuple[float, float],
                 heading_deg: float) -> tuple[Array, Array]:
    """Positions and moments of the objects in front of a subject standing at ``xy`` facing ``heading_deg``."""
    n = profile.n_near if profile.near_moment_am2 > 0 else 0
    ang = np.deg2rad(heading_deg) + rng.uniform(-0.9, 0.9, n)
    dist = rng.uniform(*profile.near_distance_m, n)
    pos = np.column_stack([xy[0] + dist * np.cos(ang), xy[1] + dist * np.sin(ang), rng.uniform(0.6, 1.3, n)])
    return pos.reshape(n, 3), _moments(rng, n, profile.near_moment_am2, profile.moment_spread)


def disturbance_ut(fieldm: MagneticField, xy: tuple[float, float]) -> float:
    """RMS deviation (µT) from the Earth field over a standing subject's sensor volume at ``xy`` (m).

    Sampled on a ring of radius 0.3 m at heights 0.3-1.6 m (legs to head).
    """
    ang = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    ring = np.stack([xy[0] + 0.3 * np.cos(ang), xy[1] + 0.3 * np.sin(ang)], -1)
    pts = np.concatenate([np.column_stack([ring, np.full(8, h)]) for h in (0.3, 0.9, 1.6)])
    d = fieldm.at(np.vstack([pts, [[xy[0], xy[1], 1.0]]])) - fieldm.earth
    return float(np.sqrt(np.mean(np.sum(d**2, axis=-1))))
