"""examples/submit_my_estimator.py runs end to end (on the small synthetic dataset, against two baselines)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from imubench import leaderboard as lb

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "submit_my_estimator.py"


def test_example_submits_and_compares(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    if not (EXAMPLE.parent / "my_estimator.py").exists():
        pytest.skip("examples/my_estimator.py (the estimator this example submits) is not written yet")
    monkeypatch.setenv(lb.ENV_VAR, str(tmp_path / "lb"))
    spec = importlib.util.spec_from_file_location("submit_my_estimator", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    comparison = module.main(scale="small", baselines=["madgwick-marg", "integral"])
    out = capsys.readouterr().out
    assert "submitted my-gyro-triad" in out and "| rank" in out
    assert "my-gyro-triad: rank " in out and " of 3 rows in release synth-mtwawinda@" in out  # among the baselines
    assert "as measured by imubench evaluate" in out  # the submitted row keeps evaluate's latency
    assert "(beta=0.041, broad_compat=False)" in out  # compare names the parameters
    assert comparison.a.startswith("my-gyro-triad@") and comparison.b.startswith("madgwick-marg@")
    assert comparison.rows[0]["segment"] == "overall" and comparison.n_trials > 0
    rows = [r for r in lb.load_rows(tmp_path / "lb") if r.name == "my-gyro-triad"]
    assert len(rows) == 1 and rows[0].kind == "submission" and rows[0].latency_ms_median is not None
    assert {r.name for r in lb.load_rows(tmp_path / "lb") if r.release == rows[0].release} == {
        "my-gyro-triad",
        "madgwick-marg",
        "integral",
    }
    entry = json.loads(next((tmp_path / "lb" / "entries").rglob("my-gyro-triad__0.1.json")).read_text())
    assert entry["summary"]["qad_mean_deg"] == pytest.approx(comparison.rows[0]["a_mean_deg"], rel=1e-9)
