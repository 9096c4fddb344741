"""A result's QAD per movement type: its trials pooled by their sequence (calibration, task, circuit, ... random)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

#: The order movement types are shown in: the recordings' sequence types from the calmest to the widest movement
#: (:data:`imubench.data.splits.SEQUENCES` names them per dataset), then any other type by name.
MOVEMENT_ORDER = ("calibration", "validation", "task", "circuit", "sequence", "random")


def qad_by_sequence(per_trial: Iterable[Mapping[str, Any]]) -> dict[str, float] | None:
    """QAD pooled per movement type (degrees): each trial's mean QAD weighted by its valid values
    (``per_segment_n``, else ``n_samples``), over the trials of one ``sequence``, in :data:`MOVEMENT_ORDER`;
    None when no trial names its sequence and has a score."""
    sums: dict[str, list[float]] = {}
    for t in per_trial:
        seq, qad = t.get("sequence"), t.get("qad_mean_deg")
        n = sum(t.get("per_segment_n") or [t.get("n_samples") or 0])
        if not isinstance(seq, str) or not seq or not isinstance(qad, int | float) or qad != qad or not n:
            continue
        acc = sums.setdefault(seq, [0.0, 0.0])
        acc[0], acc[1] = acc[0] + qad * n, acc[1] + n
    if not sums:
        return None
    order = sorted(sums, key=lambda k: (MOVEMENT_ORDER.index(k) if k in MOVEMENT_ORDER else len(MOVEMENT_ORDER), k))
    return {k: sums[k][0] / sums[k][1] for k in order}
