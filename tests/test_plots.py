"""Plots: PNG files written headless, one box per segment, one line per segment over time."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench.harness import evaluate
from imubench.plots import boxplot_figure, plot_result, qad_time_figure

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp("toyp")
    ds = make_toy_dataset(root / "toy.h5")
    return evaluate(ToyTilt(yaw_deg=5.0), ds, progress=False, out_dir=root / "res")


def test_plot_result_writes_pngs(result, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    trial = result.per_trial[1]["trial"]
    paths = plot_result(result.files["result"], out_dir=tmp_path, trial=trial)
    assert [p.name.rsplit("__", 1)[-1] for p in paths] == ["qad_box.png", f"{trial}.png"]
    for p in paths:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 5000


def test_boxplot_has_one_box_per_segment_at_the_result_median(result) -> None:  # type: ignore[no-untyped-def]
    ax = boxplot_figure(result).axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == [s["segment"] for s in result.per_segment]
    ys = [float(y) for line in ax.lines for y in line.get_ydata()]
    for seg in result.per_segment:  # median, 5th and 95th percentiles are drawn where the result says
        for key in ("qad_median_deg", "qad_p05_deg", "qad_p95_deg"):
            assert min(abs(y - seg[key]) for y in ys) < 1e-9


def test_time_plot_has_a_line_per_segment(result) -> None:  # type: ignore[no-untyped-def]
    fig = qad_time_figure(result)
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels == [s["segment"] for s in result.per_segment]
    with pytest.raises(KeyError, match="not in the predictions"):
        qad_time_figure(result, trial="nope")


def test_results_with_other_parameters_never_overwrite_each_others_pictures(tmp_path: Path) -> None:
    from test_results import ToyTilt, make_toy_dataset

    from imubench.harness import evaluate as run

    ds = make_toy_dataset(tmp_path / "toy.h5")
    a = run(ToyTilt(yaw_deg=5.0), ds, progress=False, out_dir=tmp_path / "a")
    b = run(ToyTilt(yaw_deg=9.0), ds, progress=False, out_dir=tmp_path / "b")
    pa = plot_result(a.files["result"], out_dir=tmp_path / "plots")
    pb = plot_result(b.files["result"], out_dir=tmp_path / "plots")
    assert not set(pa) & set(pb) and all(p.exists() for p in pa + pb)
