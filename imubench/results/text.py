"""The printed form of a result (what ``imubench evaluate`` shows): headline, timing, per-segment table."""

from __future__ import annotations

import math
from typing import Any

from imubench.results.movement import qad_by_sequence
from imubench.results.schema import Result


def _fmt(x: Any, digits: int = 2) -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _latency(result: Any) -> str:
    """``median [q25, q75]`` of the streaming latency (ms; the quartiles from the summary or the probe's timing),
    ``median ± std`` for a result timed before the quartiles."""
    s, timing = result.summary, getattr(result, "timing", None) or {}
    q25, q75 = (s.get(k, timing.get(k)) for k in ("latency_ms_q25", "latency_ms_q75"))
    if isinstance(q25, int | float) and isinstance(q75, int | float):
        return f"median {_fmt(s.get('latency_ms_median'), 4)} [IQR {_fmt(q25, 4)}, {_fmt(q75, 4)}]"
    return f"{_fmt(s.get('latency_ms_median'), 4)} ± {_fmt(s.get('latency_ms_std'), 4)}"


def format_result(result: Result) -> str:
    """The printed summary of a result: headline figure, QAD per movement type, timing, a per-segment table
    (degrees) and, where the segment set has a kinematic model, a per-keypoint position table (cm)."""
    from tabulate import tabulate

    s = result.summary
    by_movement = qad_by_sequence(result.per_trial) or {}
    head = (
        f"{result.name} {result.estimator.get('version', '')} on {result.dataset['name']} "
        f"(sha256 {result.dataset['sha256'][:12]}, scale {result.dataset.get('scale')}) "
        f"split {result.split['name']} ({result.split['n_trials']} trials)\n"
        f"QAD {_fmt(s.get('qad_mean_deg'))} ± {_fmt(s.get('qad_std_deg'))} deg (pooled mean ± std), "
        f"RMSE {_fmt(s.get('qad_rmse_deg'))}, heading RMSE {_fmt(s.get('heading_rmse_deg'))}, "
        f"inclination RMSE {_fmt(s.get('inclination_rmse_deg'))} deg\n"
        + (
            f"heading-aligned QAD {_fmt(s.get('qad_aligned_mean_deg'))} ± {_fmt(s.get('qad_aligned_std_deg'))} deg "
            "(one yaw per trial fitted to the reference)\n"
            if "qad_aligned_mean_deg" in s
            else ""
        )
        + (
            f"position error {_fmt(s.get('pos_mean_cm'))} ± {_fmt(s.get('pos_std_cm'))} cm (keypoints, root-relative, "
            f"pooled mean ± std), p95 {_fmt(s.get('pos_p95_cm'))} cm\n"
            if "pos_mean_cm" in s
            else ""
        )
        + (
            "QAD by movement type: " + ", ".join(f"{k} {_fmt(v)}" for k, v in by_movement.items()) + " deg\n"
            if len(by_movement) > 1
            else ""
        )
        + f"latency {_latency(result)} ms/sample "
        f"(full body), throughput {_fmt(s.get('throughput_samples_per_s'), 0)} segment-samples/s"
    )
    rows = [[r["segment"], _fmt(r.get("qad_mean_deg")), _fmt(r.get("qad_std_deg")), _fmt(r.get("qad_median_deg")),
             _fmt(r.get("qad_p95_deg")), _fmt(r.get("heading_rmse_deg")), _fmt(r.get("inclination_rmse_deg"))]
            for r in result.per_segment]  # fmt: skip
    table = tabulate(rows, headers=["segment", "mean", "std", "median", "p95", "heading RMSE", "inclination RMSE"],
                     tablefmt="github")  # fmt: skip
    if result.per_keypoint:
        krows = [[r["keypoint"], _fmt(r.get("pos_mean_cm")), _fmt(r.get("pos_median_cm")), _fmt(r.get("pos_p95_cm"))]
                 for r in result.per_keypoint]  # fmt: skip
        table += "\n\n" + tabulate(krows, headers=["keypoint", "mean (cm)", "median (cm)", "p95 (cm)"],
                                    tablefmt="github")  # fmt: skip
    if result.per_joint:
        jrows = [[f"{r['parent']} → {r['child']}", _fmt(r.get("qad_mean_deg")), _fmt(r.get("qad_median_deg")),
                  _fmt(r.get("qad_p95_deg"))] for r in result.per_joint]  # fmt: skip
        table += (f"\n\njoint angles (parent⁻¹ ⊗ child): QAD {_fmt(s.get('joint_qad_mean_deg'))} ± "
                  f"{_fmt(s.get('joint_qad_std_deg'))} deg\n")  # fmt: skip
        table += tabulate(jrows, headers=["joint", "mean (°)", "median (°)", "p95 (°)"], tablefmt="github")
    files = "".join(f"\n{kind}: {path}" for kind, path in sorted(result.files.items()) if path)
    return head + "\n\n" + table + ("\n" + files if files else "")
