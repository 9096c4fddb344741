"""The robustness study: perturbed views as the env shows them, scores equal to evaluate's, resume, the board."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_results import ToyTilt, make_toy_dataset
from typer.testing import CliRunner

from imubench import leaderboard
from imubench.cli import app
from imubench.harness import evaluate, resolve_estimator, run_job
from imubench.studies import board
from imubench.studies.perturb import CLEAN, MAG_OFF, PerturbedDataset, dropout, gyro_bias, magnetic
from imubench.studies.robustness import run_robustness, select_estimators


@pytest.fixture()
def toy(tmp_path: Path):  # type: ignore[no-untyped-def]
    return make_toy_dataset(tmp_path / "toy.h5", n_test=3, n_train=1, t=400)


def test_magnetic_levels_move_the_same_events_further(toy) -> None:  # type: ignore[no-untyped-def]
    tid = toy.split("test")[0]
    clean = toy.trial(tid)
    one = PerturbedDataset(toy, magnetic(1.0, rate_hz=0.5), seed=3).trial(tid)
    two = PerturbedDataset(toy, magnetic(2.0, rate_hz=0.5), seed=3).trial(tid)
    other = PerturbedDataset(toy, magnetic(1.0, rate_hz=0.5), seed=4).trial(tid)
    d1, d2 = one.mag - clean.mag, two.mag - clean.mag
    assert np.abs(d1).max() > 0.5  # disturbances of magnitude 1 |B_earth| are there
    np.testing.assert_allclose(d2, 2 * d1, atol=1e-5)  # common random numbers: same events, twice as strong
    assert not np.allclose(other.mag, one.mag)  # another seed draws other events
    np.testing.assert_array_equal(one.acc, clean.acc)
    np.testing.assert_array_equal(one.gyr, clean.gyr)
    np.testing.assert_array_equal(one.quat, clean.quat)  # the references are never touched


def test_dropout_and_gyro_bias_views(toy) -> None:  # type: ignore[no-untyped-def]
    tid = toy.split("test")[1]
    clean = toy.trial(tid)
    dropped = PerturbedDataset(toy, dropout(1.0), seed=0).trial(tid)
    zero = np.all(dropped.acc == 0, axis=-1)
    assert 0 < zero.mean() < 1
    assert np.all(dropped.gyr[zero] == 0) and np.all(dropped.mag[zero] == 0)
    np.testing.assert_array_equal(dropped.acc[~zero], clean.acc[~zero])
    biased = PerturbedDataset(toy, gyro_bias(5.0), seed=0).trial(tid)
    bias = biased.gyr - clean.gyr
    np.testing.assert_allclose(bias, np.broadcast_to(bias[:1], bias.shape), atol=1e-6)  # constant per segment
    assert 0.2 < np.degrees(np.abs(bias[0]).mean()) < 20  # about N(0, 5 °/s)


class SaysMagnetometer(ToyTilt):
    """Tilt turned 90° about z when the spec withholds the magnetometer, so the output shows what it was told."""

    def reset(self, spec):  # type: ignore[no-untyped-def]
        self.yaw_deg = 0.0 if spec.use_magnetometer else 90.0


def test_mag_off_zeros_the_field_and_tells_the_estimator(toy) -> None:  # type: ignore[no-untyped-def]
    tid = toy.split("test")[0]
    view = PerturbedDataset(toy, MAG_OFF)
    assert np.all(view.trial(tid).mag == 0)
    spec = resolve_estimator(SaysMagnetometer())
    on, off = run_job(spec, toy, tid).q, run_job(spec, view, tid).q
    assert on is not None and off is not None
    yaw = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(on * off, axis=-1)), 0, 1)))
    np.testing.assert_allclose(yaw, 90.0, atol=1e-3)


def test_study_scores_equal_evaluate_and_resume_cell_by_cell(toy, isolated_home: Path) -> None:  # type: ignore[no-untyped-def]
    levels = [CLEAN, magnetic(1.0, rate_hz=0.5), gyro_bias(2.0), gyro_bias(8.0)]
    names = ["integral", "madgwick-marg"]
    study = run_robustness(names, [toy], levels, progress=False)
    assert not study.failures and len(study.cells) == 8
    for name in names:
        ref = evaluate(name, toy, progress=False, out_dir=isolated_home / "res").summary["qad_mean_deg"]
        assert study.cell("toy", name, "clean").qad_mean_deg == pytest.approx(ref, abs=1e-9)
    qad = {(c.estimator, c.level): c.qad_mean_deg for c in study.cells}
    # The gyroscope-only integration ignores the field; a MARG filter does not.
    assert qad[("integral", "magnetic-1")] == qad[("integral", "clean")]
    assert qad[("madgwick-marg", "magnetic-1")] != qad[("madgwick-marg", "clean")]
    assert study.unaffected("toy", "magnetic") == ["integral"]
    # Integration drifts with the bias: the error grows with the bias level.
    assert qad[("integral", "clean")] < qad[("integral", "gyro-bias-2")] < qad[("integral", "gyro-bias-8")]
    rows = {r["estimator"]: r for r in study.summary("toy")}
    assert rows["integral"]["mean_increase_deg"] == pytest.approx(
        np.mean(
            [qad[("integral", lv)] - qad[("integral", "clean")] for lv in ("magnetic-1", "gyro-bias-2", "gyro-bias-8")]
        )
    )

    from imubench.studies.plots import degradation_figure

    title = degradation_figure(study, "toy").get_suptitle()
    assert "`" not in title and title.startswith(study.datasets[0].get("release") or "toy")  # plain text, no markdown

    again = run_robustness(names, [toy], levels, progress=False)
    assert again.n_jobs_computed == 0 and again.n_cells_cached == 8
    assert {(c.estimator, c.level): c.qad_mean_deg for c in again.cells} == qad
    # A damaged cell file is recomputed, and only that one.
    cells = sorted((isolated_home / "cache" / "studies" / "robustness").rglob("madgwick-marg__*.json"))
    damaged = next(p for p in cells if "gyro-bias-8" in str(p))
    damaged.write_text("{not json")
    third = run_robustness(names, [toy], levels, progress=False)
    assert third.n_cells_cached == 7 and third.n_jobs_computed == len(toy.split("test"))
    assert {(c.estimator, c.level): c.qad_mean_deg for c in third.cells} == qad


def test_board_section_renders_and_survives_a_bad_file(toy, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    study = run_robustness(["integral", "madgwick-imu"], [toy], [CLEAN, gyro_bias(4.0)], progress=False)
    lb = tmp_path / "board"
    paths = board.write_board(study, lb)
    assert [p.parent.name for p in paths[:-1]] == ["robustness"] and paths[-1].name == "LEADERBOARD.md"
    assert "## Robustness" in paths[-1].read_text()
    page = leaderboard.leaderboard(directory=lb)
    assert "## Robustness" in page and "| integral" in page.replace("|   ", "| ")
    section = page[page.index("## Robustness") :]
    # Ranked by the perturbed QAD: the Madgwick filter corrects tilt, the integration drifts.
    assert section.index("madgwick-imu") < section.index("integral")
    (lb / "robustness" / "broken.json").write_text("[1, 2")
    page = leaderboard.leaderboard(directory=lb)
    assert "skipped `broken.json` (local board)" in page and "madgwick-imu" in page
    assert "· local board" in page  # the study wrote the local board, and the page says so


def test_a_study_of_one_more_estimator_adds_its_row_to_the_section(toy, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    levels = [CLEAN, gyro_bias(4.0)]
    lb = tmp_path / "board"
    first = run_robustness(["integral", "madgwick-imu"], [toy], levels, progress=False)
    (path,) = board.write_board(first, lb)[:-1]
    before = json.loads(path.read_text())
    board.write_board(run_robustness(["mahony-imu"], [toy], levels, progress=False), lb)
    merged = json.loads(path.read_text())
    assert [r["estimator"] for r in merged["rows"]] == [
        r["estimator"]
        for r in sorted(
            [*before["rows"], *run_robustness(["mahony-imu"], [toy], levels, progress=False).summary("toy")],
            key=lambda r: r["graded_qad_deg"],
        )
    ]
    assert merged["qad_mean_deg"]["integral"] == before["qad_mean_deg"]["integral"]  # kept as it was
    assert set(merged["qad_mean_deg"]) == {"integral", "madgwick-imu", "mahony-imu"}
    # Another study (other levels) replaces the section: its rows could not sit in one table with the old ones.
    board.write_board(run_robustness(["mahony-imu"], [toy], [CLEAN, gyro_bias(2.0)], progress=False), lb)
    assert [r["estimator"] for r in json.loads(path.read_text())["rows"]] == ["mahony-imu"]


def test_select_estimators_by_family_and_name() -> None:
    classical = select_estimators(["classical"])
    assert "integral" in classical and "vqf-9d" not in classical
    assert select_estimators(["integral", "classical"])[0] == "integral"
    assert len(set(select_estimators(["integral", "classical"]))) == len(classical)
    assert "integral" in select_estimators() and "vqf-9d" in select_estimators()
    with pytest.raises(KeyError, match="integral"):
        select_estimators(["integrall"])


def test_cli_study_robustness_json(toy, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "out"
    res = CliRunner().invoke(
        app,
        [
            "study",
            "robustness",
            "-e",
            "integral,madgwick-imu",
            "-d",
            str(toy.path),
            "--kind",
            "gyro-bias",
            "--trials",
            "2",
            "--out",
            str(out),
            "--format",
            "json",
        ],
    )
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert [lv["id"] for lv in d["levels"]] == ["clean", "gyro-bias-1", "gyro-bias-2", "gyro-bias-5"]
    assert d["n_trials"] == {"toy": 2} and len(d["cells"]) == 8
    assert (out / "robustness-toy.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "robustness.json").read_text())["summary"] == d["summary"]
    bad = CliRunner().invoke(app, ["study", "robustness", "-d", str(toy.path), "--kind", "magnetc"])
    assert bad.exit_code == 2 and "unknown --kind magnetc" in bad.output
