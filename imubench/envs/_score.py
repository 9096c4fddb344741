"""The per-step scoring kernel of :class:`~imubench.envs.TrialEnv`: action checks and QAD in one pass.

One compiled call per step keeps the env overhead to a few microseconds for 17 segments. The QAD is the
scorer's own core, :func:`imubench.metrics.qad_terms`; only the normalisation is the env's, because an action is
any float64 (it scales by the largest component first, so a huge finite action does not overflow the norm),
while the scorer's inputs are stored float32.
"""

from __future__ import annotations

import numba
import numpy as np

from imubench import scoring
from imubench.metrics import qad_terms

OK = 0
NON_FINITE = 1
ZERO_NORM = 2
#: Quaternions shorter than this are rejected as zero: the scorer's one threshold (env, evaluate, submit).
MIN_NORM = scoring.ZERO_NORM


@numba.njit(cache=True, nogil=True, inline="always")
def _unit(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float, float]:
    """Normalise one quaternion; returns it and its original norm (0.0 for a zero quaternion)."""
    # Scale by the largest component first so huge (finite) inputs do not overflow the norm.
    m = max(abs(w), abs(x), abs(y), abs(z))
    if m == 0.0:
        return w, x, y, z, 0.0
    w /= m
    x /= m
    y /= m
    z /= m
    n = np.sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n, n * m


@numba.njit(cache=True, nogil=True)
def normalize_rows(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(N, 4)`` float64 with exactly the arithmetic :func:`score_step` applies to actions,
    so an action equal to the stored reference scores exactly 0."""
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], _ = _unit(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
    return out


@numba.njit(cache=True, nogil=True)
def score_step(action: np.ndarray, ref: np.ndarray, valid: np.ndarray, err_out: np.ndarray) -> tuple[int, int, float]:
    """Check and score one action.

    ``action`` ``(S, 4)`` float64 (any norm, either sign), ``ref`` ``(S, 4)`` unit float64 (w, x, y, z,
    segment->world), ``valid`` ``(S,)`` bool (reference present). Writes QAD in rad to ``err_out`` ``(S,)``
    (NaN where the reference is missing) and returns ``(status, bad_segment, mean_qad_rad)``; the mean is
    over valid segments (0.0 when none is valid). ``status`` is OK, NON_FINITE or ZERO_NORM.
    """
    s_count = action.shape[0]
    total = 0.0
    n_valid = 0
    for s in range(s_count):
        w = action[s, 0]
        x = action[s, 1]
        y = action[s, 2]
        z = action[s, 3]
        if not (np.isfinite(w) and np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            return NON_FINITE, s, 0.0
        w, x, y, z, n = _unit(w, x, y, z)
        if n < MIN_NORM:
            return ZERO_NORM, s, 0.0
        if not valid[s]:
            err_out[s] = np.nan
            continue
        d, e = qad_terms(w, x, y, z, ref[s, 0], ref[s, 1], ref[s, 2], ref[s, 3])
        angle = 4.0 * np.arctan2(d, e)
        err_out[s] = angle
        total += angle
        n_valid += 1
    return OK, -1, total / n_valid if n_valid else 0.0
