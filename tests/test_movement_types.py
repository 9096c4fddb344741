"""The board's movement-type section: each row's QAD pooled per sequence type, from the entries' per-trial scores."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from imubench.leaderboard.render import format_movement_section, render
from imubench.leaderboard.rows import load_rows
from imubench.results.movement import MOVEMENT_ORDER, qad_by_sequence

BOARD = Path(__file__).resolve().parent.parent / "leaderboard"


def _trial(seq: str, qad: float, n: int, subject: str = "s1") -> dict:
    return {"trial": f"{subject}_{seq}_{qad}", "sequence": seq, "subject": subject, "qad_mean_deg": qad,
            "per_segment_n": [n // 2, n - n // 2], "n_samples": n // 2}  # fmt: skip


def test_qad_by_sequence_pools_trials_by_their_valid_values_in_movement_order() -> None:
    trials = [_trial("random", 10.0, 100), _trial("task", 4.0, 50), _trial("random", 20.0, 300),
              _trial("calibration", 1.0, 10), _trial("zigzag", 3.0, 10)]  # fmt: skip
    by = qad_by_sequence(trials)
    assert by == pytest.approx({"calibration": 1.0, "task": 4.0, "random": 17.5, "zigzag": 3.0})
    assert list(by) == ["calibration", "task", "random", "zigzag"]  # known types in order, then others by name
    # Trials without a sequence or a score are left out; an entry with none has no movement scores.
    assert qad_by_sequence([{**_trial("task", 4.0, 50), "sequence": None}]) is None
    assert qad_by_sequence([{**_trial("task", 4.0, 50), "qad_mean_deg": None}]) is None
    assert qad_by_sequence([]) is None


def test_the_reference_board_pools_back_to_each_rows_headline_and_renders_the_section() -> None:
    rows = load_rows(BOARD, reference=False)
    rows = [r for r in rows if r.qad_by_sequence]
    assert len(rows) >= 40  # every fixed-split and fresh row of the committed board has per-trial sequences
    entries = {}
    for path in (BOARD / "entries").glob("*/*/*.json"):
        d = json.loads(path.read_text())
        entries[(d["dataset"]["name"], d["dataset"]["seed"], d["estimator"]["name"])] = d
    d = entries[("synth-ergowear", 0, "lstm")]
    by = qad_by_sequence(d["per_trial"])
    n = {}
    for t in d["per_trial"]:
        n[t["sequence"]] = n.get(t["sequence"], 0) + sum(t["per_segment_n"])
    pooled = sum(by[k] * n[k] for k in by) / sum(n.values())
    assert pooled == pytest.approx(d["summary"]["qad_mean_deg"], rel=1e-9)  # the same pooling as the headline
    assert set(by) == set(MOVEMENT_ORDER)  # the garment records every type
    page = render(rows, "md")
    section = page[page.index("## By movement type") :]
    assert "### By movement · synth-ergowear" in section and "| random" in section.replace("  ", " ")
    line = next(x for x in section.splitlines() if x.startswith("| lstm "))
    assert f"{by['random']:.2f}" in line and f"{d['summary']['qad_mean_deg']:.2f}" in line
    # Machine-readable forms carry the same numbers.
    row = next(r for r in rows if r.name == "lstm" and r.dataset == "synth-ergowear" and "seed-0" in r.release)
    as_json = {(x["name"], x["release"]): x for x in json.loads(render(rows, "json"))}
    assert as_json[("lstm", row.release)]["qad_by_sequence"] == pytest.approx(by)
    table = list(csv.DictReader(io.StringIO(render(rows, "csv"))))
    cell = next(x for x in table if x["name"] == "lstm" and x["release"] == row.release)["qad_by_sequence"]
    assert json.loads(cell) == pytest.approx(by)


def test_no_movement_section_without_per_trial_sequences() -> None:
    rows = load_rows(BOARD, reference=False)[:3]
    for r in rows:
        r.qad_by_sequence = None
    assert format_movement_section(rows) == "" and "## By movement type" not in render(rows, "md")
    for r in rows:  # one kind of trial: the table would repeat the headline
        r.qad_by_sequence = {"walk": r.qad_mean_deg}
    assert format_movement_section(rows) == ""


def test_leaderboard_write_rerenders_the_reference_page(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import shutil

    from typer.testing import CliRunner

    from imubench.cli import app

    ref = tmp_path / "reference"
    shutil.copytree(BOARD, ref)
    committed = (ref / "LEADERBOARD.md").read_text()
    (ref / "LEADERBOARD.md").write_text("stale\n")
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(ref))
    runner = CliRunner()
    res = runner.invoke(app, ["leaderboard", "--board", "reference", "--write"])
    assert res.exit_code == 0 and str(ref / "LEADERBOARD.md") in res.stdout
    assert (ref / "LEADERBOARD.md").read_text() == committed  # the committed page is this command's output
    for bad in (["--write"], ["--board", "reference", "--write", "-d", "synth-ergowear"]):
        res = runner.invoke(app, ["leaderboard", *bad])
        assert res.exit_code != 0 and "--board reference and nothing else" in res.stderr


def test_evaluate_prints_the_qad_of_each_movement_type(tmp_path: Path) -> None:
    import imubench
    from imubench.results.text import format_result

    small = imubench.load_dataset("synth-mtwawinda", scale="small")
    res = imubench.evaluate("madgwick-imu", small, progress=False, out_dir=tmp_path, jobs=1)
    by = qad_by_sequence(res.per_trial)
    assert by is not None and list(by) == [k for k in MOVEMENT_ORDER if k in by] and len(by) >= 4
    line = next(x for x in format_result(res).splitlines() if x.startswith("QAD by movement type: "))
    assert line == "QAD by movement type: " + ", ".join(f"{k} {v:.2f}" for k, v in by.items()) + " deg"


def test_compare_on_some_movement_types_pools_only_their_trials() -> None:
    from imubench.errors import InputError
    from imubench.leaderboard.compare import compare, format_comparison

    entries = {}
    for name in ("lstm", "madgwick-imu"):
        (path,) = (BOARD / "entries" / "synth-ergowear").glob(f"*seed-0_*/{name}__*.json")
        entries[name] = qad_by_sequence(json.loads(path.read_text())["per_trial"])
    only = compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, n_boot=200,
                   movements=["random"])  # fmt: skip
    overall = only.rows[0]
    assert (
        only.n_trials == 6 and only.movements == "random only" and "(movement: random only)" in format_comparison(only)
    )
    assert overall["a_mean_deg"] == pytest.approx(entries["lstm"]["random"])
    assert overall["b_mean_deg"] == pytest.approx(entries["madgwick-imu"]["random"])
    assert overall["ci_low_deg"] > 0  # two subjects, but 3x the error: B better
    rest = compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, n_boot=200,
                   skip_movements=["random"])  # fmt: skip
    assert rest.n_trials == 45 and rest.movements == "all but random"
    everything = compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, n_boot=200)
    assert everything.n_trials == 51 and everything.movements == ""
    fresh_rest = compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, n_boot=200,
                         section="fresh-subjects", skip_movements=["random"])  # fmt: skip
    fresh_all = compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, n_boot=200,
                        section="fresh-subjects")  # fmt: skip
    assert fresh_rest.n_subjects == 10 and 0 < fresh_rest.n_trials < fresh_all.n_trials
    assert fresh_rest.rows[0]["diff_deg"] < fresh_all.rows[0]["diff_deg"] - 3  # the random trials hold the excess
    with pytest.raises(InputError, match=r"no 'randon' trials .* Did you mean 'random'"):
        compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, movements=["randon"])
    with pytest.raises(InputError, match="no trial is left"):
        compare("lstm", "madgwick-imu", dataset="synth-ergowear", directory=BOARD, movements=["random"],
                skip_movements=["random"])  # fmt: skip


def test_the_fresh_subject_section_shows_each_rows_qad_per_movement_type() -> None:
    from imubench.leaderboard.fresh import fresh_markdown, fresh_pair, fresh_rows

    boards = [(BOARD, "reference")]
    rows = {(r.dataset, r.name): r for r in fresh_rows(boards)}
    lstm = rows[("synth-ergowear", "lstm")]
    pooled, _ = fresh_pair("lstm", "madgwick-imu", "synth-ergowear", BOARD)
    assert lstm.qad_by_sequence == pytest.approx(qad_by_sequence(pooled["per_trial"]))
    assert lstm.qad_by_sequence["random"] > 2 * lstm.qad_by_sequence["circuit"]  # the board's finding, 10 people
    page = fresh_markdown(boards)
    assert page.count("By movement type (10 subjects") == 2
    line = next(x for x in page.split("By movement type (10 subjects")[1].splitlines() if x.startswith("| lstm "))
    assert f"{lstm.qad_by_sequence['random']:.2f}" in line
