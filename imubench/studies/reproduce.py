"""Reproduce the paper's classical-filter table on the simulated datasets, side by side with the paper.

The paper (Deep Inertial Pose, Table ``tab:table_classicalfilter_results``) reports the QAD (degrees,
mean ± std pooled over every sample and segment of the test split) and the inference time (ms per
full-body sample) of six classical filters on the real Ergowear and MTw Awinda data.
:data:`imubench.paper.PAPER_CLASSICAL` holds that table as data (every name the suite uses for the paper lives in
:mod:`imubench.paper`); :func:`reproduce` runs the same six filters (registered defaults = the ahrs
defaults the paper used; its Mahony is ahrs 0.3's, ``mahony-imu-ahrs03``) on the test split of
``synth-ergowear`` and ``synth-mtwawinda`` and builds the side-by-side table; :func:`check_orderings` says
whether the filters rank as in the paper.
``reproduce(hardware="noise-free")`` runs the same filters on the same motions with every hardware error
off: the part of each filter's error that the motion alone causes (a floor no hardware parameter can lower).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pandas as pd

from imubench.errors import UnknownNameError
from imubench.paper import (
    BUDGET_PEERS,
    DATASET_FOR,
    INTEGRAL,
    MADGWICK_NO_MAG,
    MADGWICK_REJECT,
    MADGWICK_WITH_MAG,
    MAGNETOMETER_FILTERS,
    MAHONY_AHRS03,
    MAHONY_NOTE,
    NO_MAGNETOMETER_FILTERS,
    PAPER_CLASSICAL,
    PAPER_ESTIMATORS,
    PaperRow,
)

#: Relative tolerance on each mean (|ours − paper| / paper) for a row to count as reproduced.
TOLERANCE = 0.25
#: Two means closer than this (degrees) are a tie: their order is not checked.
TIE_DEG = 0.5

_LABELS = dict((e, label) for label, e in PAPER_ESTIMATORS)
_MAG = MAGNETOMETER_FILTERS
_NO_MAG = NO_MAGNETOMETER_FILTERS


def family_of(dataset_name: str) -> str:
    """The paper's dataset family ("ergowear"/"mtwawinda") of a dataset name (synth-*, cip-*)."""
    for fam in PAPER_CLASSICAL:
        if dataset_name.endswith(fam):
            return fam
    raise UnknownNameError(f"dataset {dataset_name!r} has no counterpart in the paper's table "
                   f"(expected a name ending in {' or '.join(PAPER_CLASSICAL)})")  # fmt: skip


def paper_rows_for(dataset_name: str) -> dict[str, tuple[float, float]]:
    """The paper's ``{estimator: (QAD mean, std)}`` in degrees for ``dataset_name`` (e.g. "synth-mtwawinda")."""
    return {e: (r.qad_mean, r.qad_std) for e, r in PAPER_CLASSICAL[family_of(dataset_name)].items()}


def _pairs_ok(ours: Mapping[str, float], paper: Mapping[str, float], tie: float) -> list[str]:
    """Pairs whose order differs from the paper's; a pair tied (within ``tie`` degrees) in either is skipped."""
    bad = []
    names = [e for e in paper if e in ours]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            dp, do = paper[a] - paper[b], ours[a] - ours[b]
            if abs(dp) <= tie or abs(do) <= tie:
                continue
            if (dp > 0) != (do > 0):
                bad.append(f"{a} {'>' if do > 0 else '<'} {b} (paper: {'>' if dp > 0 else '<'})")
    return bad


def check_orderings(means: Mapping[str, float], family: str, tie: float = TIE_DEG) -> dict[str, Any]:
    """Whether our QAD means (degrees, ``{estimator: mean}``) rank the filters as the paper does.

    Returns ``{"ok": bool, "claims": {claim: bool}, "pairs": [pairs out of order]}``. The claims are the
    paper's findings: on MTw Awinda the magnetometer helps (a Madgwick with magnetometer is best, Integral
    worst); on Ergowear it hurts (a no-magnetometer filter is best) and rejection helps over plain
    Madgwick with magnetometer. A claim between two means within ``tie`` degrees holds (a tie).
    """
    paper = {e: r.qad_mean for e, r in PAPER_CLASSICAL[family].items()}
    m = dict(means)
    claims: dict[str, bool] = {}

    def best_in(group: Iterable[str]) -> bool:
        g = [e for e in group if e in m]
        others = [m[e] for e in m if e not in g]
        return bool(g) and (not others or min(m[e] for e in g) <= min(others) + tie)

    if family == "mtwawinda":
        claims["madgwick with mag best"] = best_in(MADGWICK_WITH_MAG)
        if INTEGRAL in m:
            claims["integral worst"] = m[INTEGRAL] >= max(m.values()) - tie
        if _NO_MAG & m.keys() and MADGWICK_WITH_MAG & m.keys():
            claims["mag helps madgwick"] = (min(m[e] for e in MADGWICK_WITH_MAG & m.keys())
                                            <= m.get(MADGWICK_NO_MAG, float("inf")) + tie)  # fmt: skip
    else:
        claims["no-mag filter best"] = best_in(_NO_MAG)
        if _NO_MAG & m.keys() and _MAG & m.keys():
            claims["mag hurts"] = min(m[e] for e in _NO_MAG & m.keys()) <= min(m[e] for e in _MAG & m.keys()) + tie
        if m.keys() >= MADGWICK_WITH_MAG:
            plain = next(iter(MADGWICK_WITH_MAG - {MADGWICK_REJECT}))
            claims["rejection helps"] = m[MADGWICK_REJECT] <= m[plain] + tie
    pairs = _pairs_ok(m, paper, tie)
    return {"ok": all(claims.values()) and not pairs, "claims": claims, "pairs": pairs}


def build_table(measured: Sequence[Mapping[str, Any]], tolerance: float = TOLERANCE) -> pd.DataFrame:
    """Side-by-side table from measured rows ``{dataset, seed, scale, estimator, qad_mean, qad_std[, latency_ms,
    hardware]}``.

    Adds the paper's label, mean, std and time, the relative difference of the means (ours/paper − 1) and
    ``within`` (|rel| <= ``tolerance``); one row per (dataset, seed, estimator) in the paper's row order.
    """
    rows = []
    order = {e: i for i, (_, e) in enumerate(PAPER_ESTIMATORS)}
    for r in measured:
        fam = family_of(str(r["dataset"]))
        p = PAPER_CLASSICAL[fam].get(str(r["estimator"]))
        if p is None:
            continue
        rel = float(r["qad_mean"]) / p.qad_mean - 1.0
        rows.append({
            "dataset": r["dataset"], "seed": r.get("seed"), "scale": r.get("scale"),
            "hardware": r.get("hardware", "profile"), "filter": _LABELS[str(r["estimator"])],
            "estimator": r["estimator"],
            "qad_mean": float(r["qad_mean"]), "qad_std": float(r["qad_std"]),
            "paper_mean": p.qad_mean, "paper_std": p.qad_std,
            "rel_diff": rel, "within": abs(rel) <= tolerance,
            "latency_ms": r.get("latency_ms"), "paper_time_ms": p.time_ms, "_o": order[str(r["estimator"])],
        })  # fmt: skip
    cols = [
        "dataset",
        "seed",
        "scale",
        "hardware",
        "filter",
        "estimator",
        "qad_mean",
        "qad_std",
        "paper_mean",
        "paper_std",
        "rel_diff",
        "within",
        "latency_ms",
        "paper_time_ms",
    ]
    if not rows:
        return pd.DataFrame(columns=cols)
    df = pd.DataFrame(rows).sort_values(["dataset", "hardware", "seed", "_o"], kind="stable").drop(columns="_o")
    return df.reset_index(drop=True)[cols]


def orderings(df: pd.DataFrame) -> dict[tuple[str, Any], dict[str, Any]]:
    """:func:`check_orderings` for every (dataset, seed) group of a :func:`build_table` frame (key
    ``(dataset, seed)``, or ``(dataset, seed, hardware)`` for a hardware variant other than ``"profile"``)."""
    out = {}
    for (ds, hw, seed), g in df.groupby(["dataset", "hardware", "seed"], sort=True, dropna=False):
        out[_group_key(ds, seed, hw)] = check_orderings(dict(zip(g["estimator"], g["qad_mean"], strict=True)),
                                               family_of(str(ds)))  # fmt: skip
    return out


def _group_key(dataset: Any, seed: Any, hardware: Any) -> tuple[Any, ...]:
    return (str(dataset), seed) if hardware == "profile" else (str(dataset), seed, str(hardware))


def reproduce(
    scale: float | str | None = None,
    seeds: Sequence[int] = (0,),
    jobs: int | None = None,
    progress: bool = True,
    hardware: str = "profile",
) -> pd.DataFrame:
    """Run the paper's six filters on the test split of both synthetic datasets; the side-by-side table.

    ``scale``: dataset scale (None = the default); each seed is a separately generated dataset;
    ``hardware``: ``"profile"`` (the documented hardware profiles) or ``"noise-free"`` (every hardware error
    off; generated once into its own file). The frame has one row per (dataset, seed, filter): our QAD
    mean/std (degrees, pooled over the split), the paper's, ``rel_diff`` and ``within`` (±25 %);
    ``df.attrs["orderings"]`` holds :func:`orderings`.
    """
    from imubench.data import load_dataset
    from imubench.harness import evaluate

    measured = []  # an unknown ``hardware`` fails in the first load_dataset, before anything is generated
    for seed in seeds:
        for name in DATASET_FOR.values():
            ds = load_dataset(name, scale=scale, seed=int(seed), progress=progress, hardware=hardware)
            for _, est in PAPER_ESTIMATORS:
                res = evaluate(est, ds, split="test", jobs=jobs, progress=progress, cache=True)  # a rerun reuses jobs
                s = res.summary
                measured.append({"dataset": name, "seed": int(seed), "scale": res.dataset.get("scale"),
                                 "hardware": hardware, "estimator": est, "qad_mean": s["qad_mean_deg"],
                                 "qad_std": s["qad_std_deg"],
                                 "latency_ms": s.get("latency_ms_median")})  # fmt: skip
    df = build_table(measured)
    df.attrs["orderings"] = orderings(df)
    return df


def table_from_results(results: Sequence[Any]) -> pd.DataFrame:
    """The side-by-side table from harness :class:`~imubench.results.Result` objects (e.g. ``run-baselines``).

    Results on datasets other than the CIP-like ones, or of estimators outside the paper's table, are ignored.
    """
    measured = []
    for r in results:
        ds = r.dataset
        try:
            family_of(str(ds["name"]))
        except KeyError:
            continue
        s = r.summary
        measured.append({"dataset": ds["name"], "seed": ds.get("seed", 0), "scale": ds.get("scale"),
                         "estimator": r.estimator["name"], "qad_mean": s["qad_mean_deg"],
                         "qad_std": s["qad_std_deg"], "latency_ms": s.get("latency_ms_median")})  # fmt: skip
    df = build_table(measured)
    df.attrs["orderings"] = orderings(df) if len(df) else {}
    return df


def format_beside_paper(results: Sequence[Any]) -> str:
    """Markdown of our classical-filter means beside the paper's; empty when no result matches."""
    df = table_from_results(results)
    return format_reproduction(df) if len(df) else ""


def format_reproduction(df: pd.DataFrame) -> str:
    """The side-by-side table as markdown: one block per (dataset, seed), then the ordering checks."""
    lines: list[str] = []
    checks = df.attrs.get("orderings") or orderings(df)
    for (ds, hw, seed), g in df.groupby(["dataset", "hardware", "seed"], sort=True, dropna=False):
        scale = g["scale"].iloc[0]
        variant = "" if hw == "profile" else f"; {hw} hardware: every sensor, mounting and field error off"
        lines += [f"### {ds} (scale {scale}, seed {seed}{variant}), test split, QAD in degrees", "",
                  "| filter | ours | paper | diff | within ±25 % |", "|---|---|---|---|---|"]  # fmt: skip
        for _, r in g.iterrows():
            lines.append(f"| {r['filter']} | {r['qad_mean']:.2f} ± {r['qad_std']:.2f} | "
                         f"{r['paper_mean']:.2f} ± {r['paper_std']:.2f} | {100 * r['rel_diff']:+.0f} % | "
                         f"{'yes' if r['within'] else 'NO'} |")  # fmt: skip
        means = dict(zip(g["estimator"], g["qad_mean"], strict=True))
        c = checks.get(_group_key(ds, seed, hw)) or check_orderings(means, family_of(str(ds)))
        claims = ", ".join(f"{k}: {'yes' if v else 'NO'}" for k, v in c["claims"].items())
        lines += ["", f"Ordering as in the paper (ties within {TIE_DEG}° excepted): "
                      f"{'yes' if c['ok'] else 'NO'} ({claims})"]  # fmt: skip
        if c["pairs"]:
            lines.append("Out of order: " + "; ".join(c["pairs"]))
        lines.append("")
    n_in = int(df["within"].sum()) if len(df) else 0
    lines.append(f"{n_in}/{len(df)} means within ±{100 * TOLERANCE:.0f} % of the paper's.")
    if MAHONY_AHRS03 in set(df["estimator"]):
        lines += ["", MAHONY_NOTE]
    return "\n".join(lines)


__all__ = [
    "DATASET_FOR", "MAHONY_NOTE", "PAPER_CLASSICAL", "PAPER_ESTIMATORS", "TIE_DEG", "TOLERANCE", "PaperRow",
    "build_table", "check_orderings", "family_of", "format_beside_paper", "format_reproduction", "orderings",
    "paper_rows_for", "reproduce", "table_from_results",
]  # fmt: skip


#: The error budget's hardware variants, from no error source to the documented hardware.
BUDGET_VARIANTS = ("ideal", "noise-free", "profile")


def budget(
    scale: float | str | None = None,
    seed: int = 0,
    jobs: int | None = None,
    progress: bool = True,
    estimators: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Where each filter's error comes from: QAD (degrees, test split) on ``ideal`` → ``noise-free`` → ``profile``.

    ``ideal``: readings exactly in the segment frame (what the motion alone costs); ``noise-free`` adds the
    paper's pre-processing on an imperfect N-pose (static sensor-to-segment calibration, N-pose gyro bias and
    magnitudes, resampling); ``profile`` adds every sensor, mounting (sensor-to-segment offset, slip, soft
    tissue) and magnetic-field error. One row per (dataset, estimator) with the three QAD means, the two
    increments and the share of the profile's error each stage adds; ``df.attrs["floor"]`` holds the
    datasets' :func:`imubench.data.stats.error_floor` medians per variant.
    """
    from imubench.data import load_dataset
    from imubench.data.stats import error_floor
    from imubench.estimators import list_estimators
    from imubench.harness import default_jobs, evaluate

    known = {i.name for i in list_estimators()}
    names = (
        list(estimators) if estimators else [e for _, e in PAPER_ESTIMATORS] + [e for e in BUDGET_PEERS if e in known]
    )
    n_jobs = default_jobs(jobs)
    qad: dict[tuple[str, str], dict[str, float]] = {}
    floor = []
    for name in DATASET_FOR.values():
        for hw in BUDGET_VARIANTS:
            ds = load_dataset(name, scale=scale, seed=int(seed), progress=progress, hardware=hw, jobs=n_jobs)
            f = error_floor(ds).median()
            floor.append({"dataset": name, "hardware": hw, **{k: float(v) for k, v in f.items()}})
            for est in names:
                res = evaluate(est, ds, split="test", jobs=n_jobs, progress=progress, cache=True)
                qad.setdefault((name, est), {})[hw] = float(res.summary["qad_mean_deg"])
    rows = []
    for (name, est), q in qad.items():
        total = q["profile"]
        rows.append({"dataset": name, "estimator": est, "ideal": q["ideal"], "noise_free": q["noise-free"],
                     "profile": total, "calibration": q["noise-free"] - q["ideal"],
                     "hardware": total - q["noise-free"],
                     "share_motion": q["ideal"] / total if total else float("nan"),
                     "share_calibration": (q["noise-free"] - q["ideal"]) / total if total else float("nan"),
                     "share_hardware": (total - q["noise-free"]) / total if total else float("nan")})  # fmt: skip
    df = pd.DataFrame(rows)
    df.attrs["floor"] = floor
    df.attrs["scale"], df.attrs["seed"] = scale, seed
    return df


def format_budget(df: pd.DataFrame) -> str:
    """The error budget as markdown: per dataset, QAD per filter on each variant and what each stage adds."""
    lines: list[str] = []
    for name, g in df.groupby("dataset", sort=True):
        lines += [f"### {name}: QAD mean (°), test split, on ideal → noise-free → profile", "",
                  "| filter | ideal (motion) | noise-free (+ N-pose calibration) | profile (+ hardware) | "
                  "motion | calibration | hardware |", "|---|---|---|---|---|---|---|"]  # fmt: skip
        for _, r in g.iterrows():
            lines.append(f"| {r['estimator']} | {r['ideal']:.2f} | {r['noise_free']:.2f} | {r['profile']:.2f} | "
                         f"{100 * r['share_motion']:.0f} % | {100 * r['share_calibration']:+.0f} % | "
                         f"{100 * r['share_hardware']:+.0f} % |")  # fmt: skip
        floor = [f for f in df.attrs.get("floor", []) if f["dataset"] == name]
        if floor:
            lines += [
                "",
                "Readings against the reference (median segment): gyro-integration drift over 10 s, "
                "static tilt error, magnetic-direction spread (°):",
                "",
            ]
            lines += [
                f"- {f['hardware']}: {f['gyro_drift_deg']:.3g}, {f['tilt_deg']:.3g}, {f['mag_spread_deg']:.3g}"
                for f in floor
            ]
        lines.append("")
    lines.append(
        "motion / calibration / hardware: the share of the profile's QAD that the motion alone costs "
        "(ideal), that the static sensor-to-segment calibration from an imperfect N-pose adds "
        "(noise-free − ideal), and that sensor, mounting and field errors add (profile − noise-free)."
    )
    return "\n".join(lines)
