"""Magnetic field models: the Earth field plus magnetic dipoles (furniture, structures, vehicles).

The field of a dipole of moment ``m`` (A·m²) at offset ``r`` (m) is ``µ0/4π · (3 r̂ (r̂·m) − m) / |r|³``; with
µ0/4π = 0.1 µT·m³/(A·m²). A source radius softens the 1/r³ singularity (real objects are not points).
Fields are in µT in the NWU world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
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
        if self.positions.shape[0] == 0:
            return np.broadcast_to(self.earth, p.shape).copy()
        if p.shape[-1:] != (3,):
            raise ValueError(f"expected points with last axis 3, got shape {p.shape}")
        pts = np.ascontiguousarray(p.reshape(-1, 3))
        out = np.empty_like(pts)
        _dipole_field(
            pts,
            np.ascontiguousarray(self.earth, dtype=np.float64),
            np.ascontiguousarray(self.positions, dtype=np.float64),
            np.ascontiguousarray(self.moments, dtype=np.float64),
            self.radius**2,
            out,
        )
        return out.reshape(p.shape)

    def with_sources(self, positions: Array, moments: Array) -> MagneticField:
        """A copy with extra dipoles (e.g. a trial's nearby objects)."""
        return MagneticField(
            earth=self.earth,
            positions=np.concatenate([self.positions, np.reshape(positions, (-1, 3))]),
            moments=np.concatenate([self.moments, np.reshape(moments, (-1, 3))]),
            radius=self.radius,
        )


@njit(cache=True, inline="always")
def _dot3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> float:
    """``a · b`` rounded exactly as numpy's ``einsum("...i,...i->...")`` sums 3 terms: ``(a0b0 + a2b2) + a1b1``.

    The einsum inner loop adds the products in SIMD lanes and then pairs the lanes, so the middle term
    comes last; ``+ 0.0`` is its zero-initialised output (it turns a ``-0.0`` sum into ``+0.0``).
    """
    return ((a0 * b0 + a2 * b2) + a1 * b1) + 0.0


@njit(cache=True)
def _dipole_field(p, earth, positions, moments, radius2, out):  # pragma: no cover - compiled
    """Earth field plus every dipole at points ``p`` ``(N, 3)`` m into ``out`` ``(N, 3)`` µT (NWU world).

    ``earth`` ``(3,)`` µT, ``positions`` ``(D, 3)`` m, ``moments`` ``(D, 3)`` A·m², ``radius2`` the softening
    radius squared (m²). Bit for bit the float64 result of the vectorised numpy formula
    ``earth + 0.1 · Σ_d (3 r (r·m) / d² − m) / (d² √d²)`` with ``d² = r·r + radius²``, ``r = p − position``:
    the same operations in the same order (dot products as :func:`_dot3`; the dipole sum, a numpy reduction
    over a non-contiguous axis, starts from 0 and adds the dipoles in index order), without its
    ``(N, D, 3)`` temporaries.
    """
    n = p.shape[0]
    n_dip = positions.shape[0]
    for k in range(n):
        p0, p1, p2 = p[k, 0], p[k, 1], p[k, 2]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for d in range(n_dip):
            r0 = p0 - positions[d, 0]
            r1 = p1 - positions[d, 1]
            r2 = p2 - positions[d, 2]
            m0, m1, m2 = moments[d, 0], moments[d, 1], moments[d, 2]
            d2 = _dot3(r0, r1, r2, r0, r1, r2) + radius2
            rm = _dot3(r0, r1, r2, m0, m1, m2)
            den = d2 * math.sqrt(d2)
            s0 = s0 + ((3.0 * r0) * rm / d2 - m0) / den
            s1 = s1 + ((3.0 * r1) * rm / d2 - m1) / den
            s2 = s2 + ((3.0 * r2) * rm / d2 - m2) / den
        out[k, 0] = earth[0] + MU0_4PI_UT * s0
        out[k, 1] = earth[1] + MU0_4PI_UT * s1
        out[k, 2] = earth[2] + MU0_4PI_UT * s2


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
    pos = np.column_stack(
        [
            rng.uniform(-profile.extent_m, profile.extent_m, (n, 2)),
            rng.uniform(*profile.height_m, n),
        ]
    )
    return MagneticField(
        earth_field(profile),
        pos.reshape(n, 3),
        _moments(rng, n, profile.room_moment_am2, profile.moment_spread),
        profile.source_radius_m,
    )


def near_sources(
    profile: FieldProfile, rng: np.random.Generator, xy: tuple[float, float], heading_deg: float
) -> tuple[Array, Array]:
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
