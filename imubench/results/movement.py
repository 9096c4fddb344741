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
    return {k: sums[k][0] / sums[k][1] for k in sorted(sums, key=_order)}


def _order(kind: str) -> tuple[int, str]:
    return (MOVEMENT_ORDER.index(kind) if kind in MOVEMENT_ORDER else len(MOVEMENT_ORDER), kind)


def movement_columns(tables: Iterable[Mapping[str, float] | None]) -> list[str]:
    """The columns of a movement table over several rows' :func:`qad_by_sequence` results: every movement type any
    of them has, in :data:`MOVEMENT_ORDER`; empty when there are fewer than two (one kind of trial would only repeat
    the headline QAD)."""
    kinds = sorted({k for t in tables for k in t or {}}, key=_order)
    return kinds if len(kinds) > 1 else []
