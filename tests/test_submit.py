"""Submission: the suite scores predictions itself, rejects bad ones listing every problem, leaves the
leaderboard untouched, and loses nothing when two processes submit at once."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_results import ToyTilt, make_toy_dataset, offset_predictions

from imubench import leaderboard as lb
from imubench.data import Dataset
from imubench.estimators import run_trial
from imubench.harness import evaluate, trial_inputs, trial_spec


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory) -> Dataset:
    return make_toy_dataset(tmp_path_factory.mktemp("toys") / "toy.h5")


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file() and p.name != ".lock"}


def _hand_write(path: Path, arrays: dict[str, np.ndarray], ds: dict, split: str = "test") -> Path:
    with h5py.File(path, "w") as f:  # the documented layout, written without any imubench helper
        f.attrs["imubench_predictions"] = 1
        f.attrs["dataset"] = json.dumps(ds)
        f.attrs["split"] = json.dumps({"name": split})
        for tid, q in arrays.items():
            f.create_dataset(f"trials/{tid}", data=q)
    return path


def test_hand_written_predictions_score_like_evaluate(toy: Dataset, tmp_path: Path) -> None:
    est = ToyTilt(yaw_deg=5.0)
    arrays = {}
    for tid in toy.split("test"):
        tr = toy.trial(tid)
        arrays[tid] = run_trial(est, *trial_inputs(tr), trial_spec(toy, tr))  # float64, outside the harness
    path = _hand_write(tmp_path / "mine.h5", arrays, {"name": "toy", "sha256": toy.sha256})
    out = lb.submit(path, "my-tilt", meta={"version": "2"}, directory=tmp_path / "lb", dataset=toy)
    ref = evaluate(ToyTilt(yaw_deg=5.0), toy, progress=False, out_dir=tmp_path / "ev")
    assert out.created
    scored = {k: out.result.summary[k] for k in ("qad_mean_deg", "qad_std_deg", "qad_rmse_deg", "heading_rmse_deg",
                                                 "inclination_rmse_deg")}  # fmt: skip
    assert scored == {k: ref.summary[k] for k in scored}
    assert out.result.per_trial == ref.per_trial and out.result.per_segment == ref.per_segment
    entry = json.loads(out.path.read_text())
    assert entry["entry"]["kind"] == "submission" and entry["estimator"]["version"] == "2"
    assert entry["summary"]["latency_ms_median"] is None  # the suite does not time what it did not run
    assert "my-tilt" in (tmp_path / "lb" / "LEADERBOARD.md").read_text()
    again = lb.submit(path, "my-tilt", meta={"version": "2"}, directory=tmp_path / "lb", dataset=toy)
    assert not again.created


def test_submitted_numbers_are_ignored(toy: Dataset, tmp_path: Path) -> None:
    path = _hand_write(tmp_path / "p.h5", offset_predictions(toy, "test", 10.0), {"name": "toy", "sha256": toy.sha256})
    meta = {"qad_mean_deg": 0.01, "summary": {"qad_mean_deg": 0.01}}
    out = lb.submit(path, "claims", meta=meta, directory=tmp_path / "lb", dataset=toy)
    assert out.result.summary["qad_mean_deg"] == pytest.approx(10.0, abs=0.02)


def test_bad_submissions_list_every_problem_and_change_nothing(toy: Dataset, tmp_path: Path) -> None:
    d = tmp_path / "lb"
    ident = {"name": "toy", "sha256": toy.sha256}
    good = _hand_write(tmp_path / "good.h5", offset_predictions(toy, "test", 1.0), ident)
    lb.submit(good, "taken", directory=d, dataset=toy)
    before = _snapshot(d)

    ids = toy.split("test")
    bad = offset_predictions(toy, "test", 2.0)
    del bad[ids[0]]
    bad["intruder"] = np.ones((4, 3, 4))
    bad[ids[1]] = bad[ids[1]][:, :2]
    bad[ids[2]][5, 2, 0] = np.inf
    bad[ids[3]][9, 1] = 0.0
    path = _hand_write(tmp_path / "bad.h5", bad, {"name": "toy", "sha256": toy.sha256})
    with pytest.raises(lb.SubmissionError) as info:
        lb.submit(path, "taken", directory=d, dataset=toy)
    text = str(info.value)
    for needle in ("missing trial", "extra trial", "shape", "NaN/inf", "zero-norm", "already exists"):
        assert needle in text, needle
    assert len(info.value.problems) == 6

    wrong = {"name": "toy", "sha256": "ab" * 32}
    wrong_hash = _hand_write(tmp_path / "h.h5", offset_predictions(toy, "test", 1.0), wrong)
    with pytest.raises(lb.SubmissionError, match="dataset hash mismatch"):
        lb.submit(wrong_hash, "new-name", directory=d, dataset=toy)
    unknown = _hand_write(tmp_path / "u.h5", offset_predictions(toy, "test", 1.0), {"name": "nope", "sha256": "00"})
    with pytest.raises(lb.SubmissionError) as info:
        lb.submit(unknown, "bad name!", meta={"family": "alien"}, directory=d)
    text = str(info.value)
    assert "unknown dataset 'nope'" in text and "name 'bad name!'" in text and "'family' must be one of" in text
    with pytest.raises(lb.SubmissionError, match="file not found"):
        lb.submit(tmp_path / "absent.h5", "x", directory=d, dataset=toy)
    assert _snapshot(d) == before


CHILD = """
import sys
from imubench import leaderboard as lb
from imubench.data import Dataset
pred, name, lbdir, ds = sys.argv[1:5]
lb.submit(pred, name, directory=lbdir, dataset=Dataset(ds))
"""


def test_concurrent_submits_lose_nothing(toy: Dataset, tmp_path: Path) -> None:
    d = tmp_path / "lb"
    files = [_hand_write(tmp_path / f"p{i}.h5", offset_predictions(toy, "test", float(i + 1)),
                         {"name": "toy", "sha256": toy.sha256}) for i in range(2)]  # fmt: skip
    procs = [subprocess.Popen([sys.executable, "-c", CHILD, str(f), f"conc-{i}", str(d), str(toy.path)])
             for i, f in enumerate(files)]  # fmt: skip
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    rows = lb.load_rows(d)
    assert sorted(r.name for r in rows) == ["conc-0", "conc-1"]
    md = (d / "LEADERBOARD.md").read_text()
    assert "conc-0" in md and "conc-1" in md
