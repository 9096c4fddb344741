"""The Trial record: one recording of every body segment, in the suite's canonical units."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench.errors import InputError

#: Tolerance on |q| - 1 for stored reference quaternions (they are float32 on disk).
UNIT_TOLERANCE = 1e-3


class TrialValidationError(InputError):
    """A trial's content breaks the canonical format; the message names the trial and the field."""

    def __init__(self, trial_id: str, field_name: str, problem: str):
        self.trial_id = trial_id
        self.field = field_name
        super().__init__(f"trial {trial_id!r}, field {field_name!r}: {problem}")


@dataclass
class Trial:
    """One trial: MARG readings and reference orientations of ``S`` segments over ``T`` samples.

    Arrays are ``(T, S, C)``: ``acc`` specific force in g in the segment frame (+1 g up at rest),
    ``gyr`` rad/s, ``mag`` normalised so the undisturbed Earth field has norm 1, ``quat`` reference
    orientations ``(T, S, 4)`` as ``w, x, y, z`` rotating segment to NWU world (identity in T-pose; NaN rows
    where the reference was lost). Optional: ``pos`` segment positions (m, world), ``mask`` a ``(T,)``
    boolean motion mask (where the error is scored, BROAD-style), ``time`` ``(T,)`` seconds.
    """

    id: str
    subject: str
    sequence: str
    repetition: str
    fs: float
    segments: tuple[str, ...]
    acc: NDArray[np.floating[Any]]
    gyr: NDArray[np.floating[Any]]
    mag: NDArray[np.floating[Any]]
    quat: NDArray[np.floating[Any]]
    pos: NDArray[np.floating[Any]] | None = None
    mask: NDArray[np.bool_] | None = None
    time: NDArray[np.float64] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.quat.shape[0])

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    def dt(self) -> NDArray[np.float64]:
        """Seconds since the previous sample, ``(T,)``; the first entry is ``1 / fs``."""
        if self.time is None:
            return np.full(self.n_samples, 1.0 / self.fs)
        d = np.diff(self.time, prepend=self.time[0] - 1.0 / self.fs)
        return d.astype(np.float64)

    def validate(self) -> Trial:
        """Check shapes, finiteness and unit references; raise :class:`TrialValidationError` naming the field."""
        t = self.n_samples
        s = self.n_segments
        if t < 2:
            raise TrialValidationError(self.id, "quat", f"a trial needs at least 2 samples, got {t}")
        if not np.isfinite(self.fs) or self.fs <= 0:
            raise TrialValidationError(self.id, "fs", f"sampling rate must be a positive number, got {self.fs!r}")
        for name, width in (("acc", 3), ("gyr", 3), ("mag", 3), ("quat", 4), ("pos", 3)):
            arr = getattr(self, name)
            if arr is None:
                if name == "pos":
                    continue
                raise TrialValidationError(self.id, name, "missing")
            if arr.shape != (t, s, width):
                raise TrialValidationError(self.id, name, f"expected shape ({t}, {s}, {width}), got {arr.shape}")
            if name in ("acc", "gyr", "mag") and not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))[0]
                raise TrialValidationError(
                    self.id, name, f"non-finite value at sample {bad[0]}, segment {bad[1]}; inputs must be finite"
                )
        q = np.asarray(self.quat, dtype=np.float64)
        rows = np.all(np.isfinite(q), axis=-1)
        partial = np.any(np.isfinite(q), axis=-1) & ~rows
        if np.any(partial):
            bad = np.argwhere(partial)[0]
            raise TrialValidationError(self.id, "quat", f"partly NaN quaternion at sample {bad[0]}, segment {bad[1]}")
        n = np.linalg.norm(np.where(rows[..., None], q, 1.0), axis=-1)
        off = rows & (np.abs(n - 1.0) > UNIT_TOLERANCE)
        if np.any(off):
            bad = np.argwhere(off)[0]
            raise TrialValidationError(
                self.id,
                "quat",
                f"reference quaternion not unit at sample {bad[0]}, segment {bad[1]} (norm {n[tuple(bad)]:.6f})",
            )
        if self.mask is not None and self.mask.shape != (t,):
            raise TrialValidationError(self.id, "mask", f"expected shape ({t},), got {self.mask.shape}")
        if self.time is not None:
            if self.time.shape != (t,):
                raise TrialValidationError(self.id, "time", f"expected shape ({t},), got {self.time.shape}")
            if not np.all(np.diff(self.time) > 0):
                raise TrialValidationError(self.id, "time", "timestamps must be strictly increasing")
        return self
