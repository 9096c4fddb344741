"""The submit flow as a user follows it: predictions of ``imubench evaluate`` keep the latency it measured, a
missing version is stated, and the same predictions are one row (a second name or version is refused)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_results import make_toy_dataset

from imubench import leaderboard as lb
from imubench.data import Dataset
from imubench.harness import evaluate


@pytest.fixture()
def evaluated(isolated_home: Path, tmp_path: Path) -> tuple[Dataset, object]:
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=4, name="toy")
    return ds, evaluate("integral", ds, progress=False)


def test_a_submitted_evaluate_run_keeps_its_measured_latency(evaluated, tmp_path: Path) -> None:
    ds, res = evaluated
    out = lb.submit(res.files["predictions"], "mine", meta={"version": "1"}, directory=tmp_path / "lb", dataset=ds)
    entry = json.loads(out.path.read_text())
    assert entry["summary"]["latency_ms_median"] == res.summary["latency_ms_median"] is not None
    assert entry["summary"]["latency_ms_std"] == res.summary["latency_ms_std"]
    assert entry["timing"]["latency_ms_q25"] == res.timing["latency_ms_q25"]
    assert entry["provenance"]["latency"]["measured_by"] == "imubench evaluate"
    assert entry["provenance"]["latency"]["result_file"] == Path(res.files["result"]).name
    (row,) = [r for r in lb.load_rows(tmp_path / "lb") if r.name == "mine"]
    assert row.latency_ms_median == res.summary["latency_ms_median"] and row.latency_ms_q25 is not None
    assert any("as measured by imubench evaluate" in n for n in out.notes)


def test_a_result_of_other_predictions_lends_no_latency(evaluated, tmp_path: Path) -> None:
    ds, res = evaluated
    result_path = Path(res.files["result"])
    d = json.loads(result_path.read_text())
    d["provenance"]["predictions_sha256"] = "0" * 64  # the result beside the file is not of these predictions
    result_path.write_text(json.dumps(d))
    out = lb.submit(res.files["predictions"], "mine", meta={"version": "1"}, directory=tmp_path / "lb", dataset=ds)
    assert out.result.summary["latency_ms_median"] is None and out.result.provenance["latency"] is None


def test_the_same_predictions_under_a_second_name_or_version_are_refused(evaluated, tmp_path: Path) -> None:
    ds, res = evaluated
    board = tmp_path / "lb"
    first = lb.submit(res.files["predictions"], "mine", meta={"version": "1"}, directory=board, dataset=ds)
    before = sorted(p.name for p in board.rglob("*.json"))
    for name, version in (("mine-again", "1"), ("mine", "2")):
        with pytest.raises(lb.SubmissionError, match=r"already on the board as 'mine' version '1'.*one row"):
            lb.submit(res.files["predictions"], name, meta={"version": version}, directory=board, dataset=ds)
    assert sorted(p.name for p in board.rglob("*.json")) == before
    again = lb.submit(res.files["predictions"], "mine", meta={"version": "1"}, directory=board, dataset=ds)
    assert again.path == first.path and not again.created  # the identical entry: still a no-op


def test_a_missing_version_is_stated_and_version_can_be_given(evaluated, tmp_path: Path) -> None:
    ds, res = evaluated
    out = lb.submit(res.files["predictions"], "mine", directory=tmp_path / "a", dataset=ds)
    assert out.result.estimator["version"] == "0"
    assert any("no version given" in n and "recorded as '0'" in n for n in out.notes)
    out = lb.submit(res.files["predictions"], "mine", version="2.1", directory=tmp_path / "b", dataset=ds)
    assert out.result.estimator["version"] == "2.1" and out.path.name == "mine__2.1.json" and not out.notes[:-1]
    with pytest.raises(lb.SubmissionError, match="differ"):
        lb.submit(res.files["predictions"], "m", meta={"version": "3"}, version="2", directory=tmp_path / "c",
                  dataset=ds)  # fmt: skip


def test_the_cli_states_the_default_version(tmp_path: Path) -> None:
    env = {**os.environ, "IMUBENCH_LEADERBOARD": str(tmp_path / "lb")}
    cli = [sys.executable, "-c", "from imubench.cli import main; main()"]
    res = subprocess.run([*cli, "evaluate", "integral", "-d", "synth-mtwawinda", "--scale", "small", "-q"],
                         capture_output=True, text=True, env=env, check=True)  # fmt: skip
    result = json.loads(Path(res.stdout.rsplit("-> ", 1)[1].strip()).read_text())
    pred = result["files"]["predictions"]
    sub = subprocess.run([*cli, "submit", pred, "-n", "cli-mine"], capture_output=True, text=True, env=env)
    assert sub.returncode == 0, sub.stderr
    assert "note: no version given (--version V" in sub.stderr and "recorded as '0'" in sub.stderr
    assert "as measured by imubench evaluate" in sub.stderr
    dup = subprocess.run([*cli, "submit", pred, "-n", "cli-other", "--version", "1"], capture_output=True,
                         text=True, env=env)  # fmt: skip
    assert dup.returncode == 2 and "already on the board as 'cli-mine' version '0'" in dup.stderr
    assert dup.stderr.count("\n") == 1
