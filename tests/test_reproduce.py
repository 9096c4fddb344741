"""The paper-reproduction table: structure, tolerance and the ordering checker, on constructed inputs."""

from pathlib import Path

import pytest

from imubench.studies.reproduce import (
    PAPER_CLASSICAL,
    PAPER_ESTIMATORS,
    build_table,
    check_orderings,
    format_reproduction,
    orderings,
    paper_rows_for,
)


def _measured(dataset: str, factor: float = 1.0, seed: int = 0, **override: float) -> list[dict]:
    fam = dataset.split("-", 1)[1]
    rows = []
    for _, est in PAPER_ESTIMATORS:
        p = PAPER_CLASSICAL[fam][est]
        rows.append(
            {
                "dataset": dataset,
                "seed": seed,
                "scale": 0.1,
                "estimator": est,
                "qad_mean": override.get(est.replace("-", "_"), p.qad_mean * factor),
                "qad_std": p.qad_std,
            }
        )
    return rows


def test_paper_table_is_the_papers_and_rows_map_to_estimators():
    assert PAPER_CLASSICAL["ergowear"]["madgwick-imu"].qad_mean == 20.71
    assert PAPER_CLASSICAL["mtwawinda"]["madgwick-marg-reject"].qad_std == 6.75
    assert PAPER_CLASSICAL["mtwawinda"]["integral"].time_ms == 0.19
    rows = paper_rows_for("synth-mtwawinda")
    assert rows["integral"] == (17.03, 17.79) and len(rows) == 6
    assert paper_rows_for("cip-ergowear")["ekf-marg"] == (27.48, 20.56)
    with pytest.raises(KeyError, match="paper"):
        paper_rows_for("broad")


def test_table_has_both_columns_relative_difference_and_tolerance():
    measured = _measured("synth-mtwawinda", 1.2) + _measured("synth-ergowear", 1.0, madgwick_imu=30.0)
    df = build_table(measured)
    assert len(df) == 12
    assert list(df["filter"][:2]) == ["Mahony (w/o mag)", "Madgwick (w/o mag)"]  # paper order, per dataset
    mtw = df[df.dataset == "synth-mtwawinda"]
    assert mtw["rel_diff"].round(6).eq(0.2).all() and mtw["within"].all()
    ew = df[df.dataset == "synth-ergowear"].set_index("estimator")
    assert ew.loc["madgwick-imu", "rel_diff"] == pytest.approx(30.0 / 20.71 - 1)
    assert not ew.loc["madgwick-imu", "within"] and ew.loc["integral", "within"]
    text = format_reproduction(df)
    assert "| Madgwick (w/o mag) | 30.00 ± 20.34 | 20.71 ± 20.34 | +45 % | NO |" in text
    assert "11/12 means within ±25 %" in text and "`mahony-imu-ahrs03`" in text


def test_paper_values_satisfy_their_own_orderings():
    for fam in PAPER_CLASSICAL:
        means = {e: r.qad_mean for e, r in PAPER_CLASSICAL[fam].items()}
        c = check_orderings(means, fam)
        assert c["ok"] and all(c["claims"].values()) and not c["pairs"], c


def test_ordering_checker_catches_the_claims_and_allows_ties():
    mtw = {e: r.qad_mean for e, r in PAPER_CLASSICAL["mtwawinda"].items()}
    # Integral no longer worst: a pair and the claim fail.
    c = check_orderings({**mtw, "integral": 9.0}, "mtwawinda")
    assert not c["ok"] and not c["claims"]["integral worst"] and c["pairs"]
    # Madgwick with mag slightly worse than without, but within the 0.5° tie: still fine for that pair.
    c = check_orderings({**mtw, "madgwick-marg": 8.0, "madgwick-imu": 7.7, "mahony-imu-ahrs03": 8.9}, "mtwawinda")
    assert c["claims"]["madgwick with mag best"]
    ew = {e: r.qad_mean for e, r in PAPER_CLASSICAL["ergowear"].items()}
    # Magnetometer helping on the garment data contradicts the paper.
    c = check_orderings({**ew, "madgwick-marg": 15.0}, "ergowear")
    assert not c["ok"] and not c["claims"]["no-mag filter best"] and not c["claims"]["mag hurts"]
    # Rejection worse than plain Madgwick with mag by more than the tie.
    c = check_orderings({**ew, "madgwick-marg-reject": 24.0}, "ergowear")
    assert not c["claims"]["rejection helps"] and not c["ok"]


def test_orderings_are_per_dataset_and_seed():
    df = build_table(_measured("synth-ergowear", seed=0) + _measured("synth-ergowear", seed=1, integral=5.0))
    checks = orderings(df)
    assert checks[("synth-ergowear", 0)]["ok"] and not checks[("synth-ergowear", 1)]["ok"]
    df.attrs["orderings"] = checks
    assert format_reproduction(df).count("Ordering as in the paper") == 2


def test_beside_paper_from_results_keeps_only_paper_rows() -> None:
    from types import SimpleNamespace

    from imubench.studies.reproduce import format_beside_paper, table_from_results

    def res(ds: str, est: str, mean: float) -> SimpleNamespace:
        return SimpleNamespace(
            dataset={"name": ds, "seed": 0, "scale": 1.0},
            estimator={"name": est},
            summary={"qad_mean_deg": mean, "qad_std_deg": 1.0, "latency_ms_median": 0.01},
        )

    results = [res("synth-mtwawinda", "madgwick-marg", 7.87 * 1.1), res("synth-mtwawinda", "vqf-9d", 3.0),
               res("broad", "madgwick-marg", 5.0), res("synth-mtwawinda", "integral", 17.03 * 0.5)]  # fmt: skip
    df = table_from_results(results)
    assert list(df["estimator"]) == ["madgwick-marg", "integral"]
    assert list(df["within"]) == [True, False]
    text = format_beside_paper(results)
    assert "synth-mtwawinda" in text and "1/2 means within ±25 %" in text
    assert format_beside_paper([res("broad", "madgwick-marg", 5.0)]) == ""


def test_hardware_variant_gets_its_own_block_and_ordering_key():
    rows = _measured("synth-mtwawinda") + [
        dict(r, hardware="noise-free", qad_mean=r["qad_mean"] / 2) for r in _measured("synth-mtwawinda")
    ]
    df = build_table(rows)
    assert sorted(df["hardware"].unique()) == ["noise-free", "profile"] and len(df) == 12
    checks = orderings(df)
    assert set(checks) == {("synth-mtwawinda", 0), ("synth-mtwawinda", 0, "noise-free")}
    text = format_reproduction(df)
    assert text.count("### synth-mtwawinda") == 2
    assert "(scale 0.1, seed 0; noise-free hardware: every sensor, mounting and field error off)" in text
    assert "| Integral | 8.52 ± 17.79 | 17.03 ± 17.79 | -50 % | NO |" in text


def test_a_rerun_of_reproduce_reuses_the_job_cache(isolated_home) -> None:  # type: ignore[no-untyped-def]
    from imubench.paths import cache_dir, data_home
    from imubench.studies.reproduce import reproduce

    def stored() -> dict[Path, int]:  # the job cache and the predictions files that keep finished jobs
        files = [*(cache_dir() / "jobs").rglob("*.npz"), *data_home().rglob("*.predictions.h5")]
        return {p: p.stat().st_mtime_ns for p in files}

    first = reproduce(seeds=[0], scale="small", progress=False)
    cached = stored()
    assert cached and not list((cache_dir() / "jobs").rglob("*.npz"))  # every job kept once, with its result
    again = reproduce(seeds=[0], scale="small", progress=False)
    # Nothing was computed again: the same files, none rewritten, and the same table.
    assert stored() == cached
    assert again.equals(first)
