"""Smooth signals for the simulator: uniform cubic B-splines and low-pass random knots.

Motion is stored as control points on a uniform knot grid and evaluated at any time with a cubic
B-spline, which is C2: positions, velocities and accelerations are continuous, so the simulated
accelerometer (a second derivative) is well defined everywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def evaluate(knots: Array, spacing: float, t: Array) -> Array:
    """Evaluate a uniform cubic B-spline with control points ``knots`` ``(K, C)`` at times ``t`` (s).

    Control point ``j`` sits at time ``j * spacing``; the ends are clamped by repeating the edge points.
    Returns ``(len(t), C)``.
    """
    c = np.asarray(knots, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 2:
        raise ValueError(f"knots must be (K >= 2, C), got shape {c.shape}")
    # Pad so that every t in [0, (K-1)·spacing] has its four supporting points.
    cp = np.concatenate([c[:1], c, c[-1:], c[-1:]], axis=0)
    u = np.clip(np.asarray(t, dtype=np.float64) / spacing, 0.0, c.shape[0] - 1.0)
    i = np.minimum(np.floor(u).astype(np.int64), c.shape[0] - 2)
    s = (u - i)[:, None]
    s2, s3 = s * s, s * s * s
    b0 = (1 - s) ** 3 / 6.0
    b1 = (3 * s3 - 6 * s2 + 4) / 6.0
    b2 = (-3 * s3 + 3 * s2 + 3 * s + 1) / 6.0
    b3 = s3 / 6.0
    return b0 * cp[i] + b1 * cp[i + 1] + b2 * cp[i + 2] + b3 * cp[i + 3]


def lowpass_noise(rng: np.random.Generator, n: int, channels: int, rate: float, cutoff: float) -> Array:
    """Gaussian-spectrum low-pass noise ``(n, channels)`` sampled at ``rate`` Hz, unit std per channel.

    ``cutoff`` (Hz) is the frequency where the spectrum falls to 1/e; the result is smooth and stationary.
    """
    if n < 2:
        return np.zeros((max(n, 0), channels))
    # Pad to avoid the wrap-around of the circular FFT filter joining both ends.
    m = n + int(2 * rate / max(cutoff, 1e-3)) + 8
    w = rng.standard_normal((m, channels))
    f = np.fft.rfftfreq(m, 1.0 / rate)
    spec = np.fft.rfft(w, axis=0) * np.exp(-((f / cutoff) ** 2))[:, None]
    x = np.fft.irfft(spec, n=m, axis=0)[:n]
    sd = x.std(axis=0)
    return x / np.where(sd > 0, sd, 1.0)


def smoothstep(x: Array) -> Array:
    """Quintic ramp 0→1 on ``[0, 1]`` with zero first and second derivatives at both ends (C2 blends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6 * x - 15) + 10)
