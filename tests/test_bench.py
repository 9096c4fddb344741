"""Speed benchmark: structure and internal consistency of the table (no timing thresholds)."""

from __future__ import annotations

import numpy as np

from imubench import rotations as rot
from imubench.bench import COLUMNS, bench_signal, format_bench, ratios, run_bench


def test_bench_signal_is_consistent() -> None:
    sig = bench_signal(50, 3, 100.0, seed=1)
    assert sig["acc"].shape == (50, 3, 3) and sig["quat"].shape == (50, 3, 4)
    up = rot.rotate(sig["quat"], sig["acc"])
    np.testing.assert_allclose(up.mean(axis=(0, 1)), [0, 0, 1], atol=0.01)


def test_bench_table_structure() -> None:
    df = run_bench(segments=3, seconds=0.1, fs=100.0, repeats=1, full_body=(2,), ahrs_samples=10,
                   filters=("madgwick-marg", "mahony-marg", "ekf-marg"))  # fmt: skip
    assert list(df.columns) == COLUMNS
    ours = df[df["impl"] == "imubench"]
    # every filter: stream at 2 and 3 segments, batch at 3 segments
    assert sorted(ours.groupby("filter").size().tolist()) == [3, 3, 3]
    assert set(ours[ours["mode"] == "batch"]["segments"]) == {3}
    assert (df["us_per_sample_segment"] > 0).all()
    # both units describe the same time
    np.testing.assert_allclose(df["ms_per_sample"] * 1e3, df["us_per_sample_segment"] * df["segments"])
    r = ratios(df, segments=3)
    if (df["impl"] == "ahrs").any():
        row = r[r["ours"] == "madgwick-marg (batch)"].iloc[0]
        peer = df[(df["impl"] == "ahrs") & (df["filter"] == "madgwick-marg")]["us_per_sample_segment"].iloc[0]
        mine = ours[(ours["filter"] == "madgwick-marg") & (ours["mode"] == "batch")]["us_per_sample_segment"].iloc[0]
        assert row["speedup"] == peer / mine
    text = format_bench(df, segments=3)
    assert "speed-ups" in text and "stream ms/sample, 2 seg" in text
    from imubench.estimators import list_estimators

    if "riann" in {i.name for i in list_estimators()}:  # the learned peer is timed through the registry
        assert set(df[df["filter"] == "riann"]["mode"]) == {"batch", "stream"}
