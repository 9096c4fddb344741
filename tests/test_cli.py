"""The command line: JSON output is pure JSON, errors are one clear line with a non-zero exit."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from imubench.cli import app

runner = CliRunner()


def run(*args: str) -> tuple[int, str, str]:
    res = runner.invoke(app, list(args))
    return res.exit_code, res.stdout, res.stderr


def test_datasets_json_lists_every_catalog_name() -> None:
    code, out, _ = run("datasets", "--format", "json")
    assert code == 0
    names = {row["name"] for row in json.loads(out)}
    assert names == {"synth-ergowear", "synth-mtwawinda", "cip-ergowear", "cip-mtwawinda", "broad"}


def test_estimators_json_has_the_classical_baselines_with_paper_defaults() -> None:
    code, out, _ = run("estimators", "--format", "json", "--family", "classical")
    assert code == 0
    rows = {r["name"]: r for r in json.loads(out)}
    assert rows["madgwick-marg"]["params"]["beta"] == pytest.approx(0.041)
    assert rows["madgwick-imu"]["params"]["beta"] == pytest.approx(0.033)
    assert (rows["mahony-imu"]["params"]["kp"], rows["mahony-imu"]["params"]["ki"]) == (1.0, 0.3)


def test_generate_then_datasets_reports_split_sizes() -> None:
    code, out, _ = run("generate", "synth-mtwawinda", "--scale", "small", "--format", "json")
    assert code == 0
    info = json.loads(out)
    assert {k: v["subjects"] for k, v in info["splits"].items()} == {"train": 7, "val": 1, "test": 2}
    assert {k: v["trials"] for k, v in info["splits"].items()} == {"train": 117, "val": 20, "test": 41}
    code, out, _ = run("datasets", "--format", "json")
    present = [r for r in json.loads(out) if r["present"]]
    assert any(r["sha256"] == info["sha256"] and r["seed"] == 0 and r["hardware"] == "profile" for r in present)


def test_generate_noise_free_variant_is_listed_apart() -> None:
    code, out, _ = run("generate", "synth-ergowear", "--scale", "small", "--hardware", "noise-free", "--format",
                       "json")  # fmt: skip
    assert code == 0, out
    clean = json.loads(out)
    assert clean["hardware"] == "noise-free" and "noise-free" in clean["path"]
    code, out, _ = run("generate", "synth-ergowear", "--scale", "small", "--format", "json")
    noisy = json.loads(out)
    assert noisy["hardware"] == "profile" and noisy["sha256"] != clean["sha256"]
    code, out, _ = run("datasets", "--format", "json")
    listed = {(r["hardware"], r["sha256"]) for r in json.loads(out) if r["name"] == "synth-ergowear" and r["present"]}
    assert {("noise-free", clean["sha256"]), ("profile", noisy["sha256"])} <= listed


def test_evaluate_json_is_a_valid_result() -> None:
    from imubench.results import Result

    code, out, _ = run("evaluate", "madgwick-marg", "-d", "synth-mtwawinda", "--scale", "small",
                       "--param", "beta=0.1", "--format", "json")  # fmt: skip
    assert code == 0, out
    result = Result.from_dict(json.loads(out))
    assert result.estimator["params"]["beta"] == 0.1
    assert result.split["n_trials"] == 41
    assert 0 < result.qad_mean_deg < 90


def test_check_command_passes_for_a_baseline() -> None:
    code, out, _ = run("check", "mahony-marg", "--format", "json")
    assert code == 0
    assert json.loads(out)["passed"] is True


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["evaluate", "madgwik-marg", "-d", "synth-mtwawinda", "--scale", "small"], "Did you mean 'madgwick-marg'"),
        (["evaluate", "madgwick-marg", "-d", "synth-mtw"], "unknown dataset 'synth-mtw'"),
        (["evaluate", "madgwick-marg", "-d", "cip-ergowear"], "imubench import cip-ergowear"),
        (["evaluate", "madgwick-marg", "-d", "synth-mtwawinda", "--scale", "small", "-p", "gain=1"],
         "no parameter(s) ['gain']"),
        (["generate", "synth-ergowear", "--scale", "-1"], "--scale must be positive"),
        (["generate", "synth-ergowear", "--scale", "small", "--hardware", "quiet"],
         "unknown hardware variant 'quiet'; expected one of profile, noise-free"),
        (["reproduce", "--hardware", "quiet"], "unknown hardware variant 'quiet'"),
        (["home", "--clear", "cache", "--clear", "cach"], "unknown data-home area 'cach'. Did you mean 'cache'"),
        (["study", "robustness", "-e", "user", "--trials", "1"], "no registered estimator has family 'user'"),
        (["study", "robustness", "-e", "integral", "--trials", "0"], "--trials must be a positive count"),
        (["study", "ablations", "--budget", "bogus"], "unknown budget 'bogus'"),
        (["run-baselines", "-d", "synth-mtwawinda", "--scale", "small", "--job-timeout", "-3"],
         "job_timeout must be a positive number of seconds"),
        (["reproduce", "--budget", "--hardware", "bogus"], "unknown hardware variant 'bogus'"),
        (["reproduce", "--budget", "--hardware", "ideal"], "--budget compares every hardware variant itself"),
        (["reproduce", "--seed", "-1"], "--seed must be a non-negative dataset seed, got -1"),
        (["bench", "--seconds", "nan"], "--seconds"),
        (["bench", "--seconds", "1e12"], "at most 1,000,000 samples"),
        (["animate", "r.json", "--dpi", "0"], "--dpi must be between 1 and 600"),
        (["animate", "r.json", "--fps", "nan"], "--fps must be a positive number"),
        (["train", "lstm", "-d", "synth-mtwawinda", "--scale", "small", "-p", "hidden=abc", "--dry-run"],
         "parameter 'hidden' of estimator 'lstm' expects an integer, got 'abc'"),
        (["train", "lstm", "-d", "synth-mtwawinda", "--scale", "small", "-p", "layers=0", "--dry-run"],
         "parameter 'layers' must be an integer >= 1"),
    ],
)  # fmt: skip
def test_bad_input_is_one_clear_line(args: list[str], message: str, tmp_path: Path) -> None:
    env = {**os.environ, "IMUBENCH_HOME": os.environ["IMUBENCH_HOME"]}
    proc = subprocess.run([sys.executable, "-c", "from imubench.cli import main; main()", *args],
                          capture_output=True, text=True, env=env, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_submitting_a_text_file_is_one_line_naming_the_problem_once(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("not predictions\n")
    proc = subprocess.run([sys.executable, "-c", "from imubench.cli import main; main()", "submit", "notes.txt",
                           "-n", "mine"], capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.count("submission rejected") == 1, proc.stderr
    assert proc.stderr.startswith("error: submission rejected (leaderboard unchanged): not a readable HDF5 file")


def test_stats_tables_name_their_rows() -> None:
    code, out, _ = run("datasets", "--stats", "synth-mtwawinda", "--scale", "small", "--format", "json")
    assert code == 0
    data = json.loads(out)
    assert [r["sensor"] for r in data["descriptive"]] == ["Acc", "Gyr", "Mag"]
    assert [r["split"] for r in data["splits"]] == ["train", "val", "test"]
    code, out, _ = run("datasets", "--stats", "synth-mtwawinda", "--scale", "small")
    assert code == 0 and "| Gyr " in out and "| test " in out


def test_home_sizes_each_area_and_clears_only_what_is_named(isolated_home: Path) -> None:
    (isolated_home / "datasets" / "synth-ergowear").mkdir(parents=True)
    (isolated_home / "datasets" / "synth-ergowear" / "d.h5").write_bytes(b"d" * 3000)
    (isolated_home / "cache" / "jobs").mkdir(parents=True)
    for i in range(3):
        (isolated_home / "cache" / "jobs" / f"{i}.npz").write_bytes(b"j" * 1000)
    (isolated_home / "shipped-runs").mkdir()
    (isolated_home / "shipped-runs" / "w.pt").write_bytes(b"w" * 10)

    code, out, _ = run("home", "--format", "json")
    assert code == 0
    areas = {a["name"]: a for a in json.loads(out)["areas"]}
    assert (areas["datasets"]["bytes"], areas["cache"]["files"], areas["cache"]["bytes"]) == (3000, 3, 3000)
    assert areas["cache"]["recomputable"] and not areas["datasets"]["recomputable"]
    assert areas["shipped-runs"]["bytes"] == 10 and "not an imubench area" in areas["shipped-runs"]["holds"]

    res = runner.invoke(app, ["home", "--clear", "datasets"], input="n\n")  # asked first: declined, kept
    assert res.exit_code == 1 and (isolated_home / "datasets" / "synth-ergowear" / "d.h5").is_file()
    code, out, err = run("home", "--clear", "cache", "--format", "json")  # recomputable: no question
    assert code == 0 and "cleared cache: 3.0 kB freed" in err
    areas = {a["name"]: a for a in json.loads(out)["areas"]}
    assert not (isolated_home / "cache").exists() and areas["cache"]["bytes"] == 0
    assert areas["datasets"]["bytes"] == 3000 and areas["shipped-runs"]["bytes"] == 10
    assert not [p for p in isolated_home.iterdir() if p.name.startswith(".")]  # nothing left half deleted


def test_home_sizes_and_clears_the_leaderboard_where_imubench_leaderboard_puts_it(
    isolated_home: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    board = tmp_path / "elsewhere" / "board"
    (board / "entries" / "d").mkdir(parents=True)
    (board / "entries" / "d" / "e.json").write_bytes(b"e" * 500)
    monkeypatch.setenv("IMUBENCH_LEADERBOARD", str(board))
    code, out, _ = run("home", "--format", "json")
    areas = {a["name"]: a for a in json.loads(out)["areas"]}
    assert code == 0 and areas["leaderboard"]["bytes"] == 500 and areas["leaderboard"]["path"] == str(board)
    code, _, err = run("home", "--clear", "leaderboard", "-y")
    assert code == 0 and "500 B freed" in err and not board.exists()


@pytest.mark.parametrize("content", [b"", b"\x89HDF\r\n\x1a\n truncated"])
def test_datasets_verify_fails_on_a_file_it_cannot_read(content: bytes, tmp_path: Path) -> None:
    broken = tmp_path / "datasets" / "synth-mtwawinda" / "synth-mtwawinda_scale-1_seed-0.h5"
    broken.parent.mkdir(parents=True)
    broken.write_bytes(content)
    env = {**os.environ, "IMUBENCH_HOME": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-c", "from imubench.cli import main; main()", "datasets", "--verify"],
                          capture_output=True, text=True, env=env, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "synth-mtwawinda_scale-1_seed-0.h5: UNREADABLE" in proc.stdout


def test_estimators_list_shows_versions_and_defaults_as_written() -> None:
    out = runner.invoke(app, ["estimators"]).output
    line = next(row for row in out.splitlines() if row.startswith("| ekf-marg "))
    assert "| 1.0 " in line and "mag_var=0.64," in line and "p0=1.0" in line


def test_a_stopped_generation_leaves_no_partial_file(tmp_path: Path) -> None:
    import signal
    import time

    env = {**os.environ, "IMUBENCH_HOME": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-c", "from imubench.cli import main; main()", "generate",
                             "synth-mtwawinda", "-j", "1"], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    folder = tmp_path / "datasets" / "synth-mtwawinda"
    deadline = time.monotonic() + 60
    while not list(folder.glob("*.tmp")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert list(folder.glob("*.tmp")), "the generation never started writing"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 143
    assert not list(folder.glob("*.tmp")) and not list(folder.glob("*.h5"))


def test_evaluate_quiet_prints_one_line_and_no_progress() -> None:
    code, out, err = run("evaluate", "madgwick-marg", "-d", "synth-mtwawinda", "--scale", "small", "-j", "1", "-q")
    assert code == 0 and len(out.strip().splitlines()) == 1, out
    assert out.startswith("madgwick-marg on synth-mtwawinda test: QAD ") and out.strip().endswith(".json")
    assert "jobs (estimator x trial)" not in err  # no progress bar


def test_compare_two_reference_rows_in_a_new_data_home(isolated_home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 29's example: nothing evaluated locally, the committed board's rows are compared (read only)."""
    committed = Path(__file__).resolve().parents[1] / "leaderboard"
    monkeypatch.setenv("IMUBENCH_REFERENCE_LEADERBOARD", str(committed))
    code, out, err = run("compare", "madgwick-marg", "mahony-imu", "-d", "synth-mtwawinda", "--n-boot", "200",
                         "--format", "json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    entries = {e["estimator"]["name"]: e for e in map(json.loads, (p.read_text() for p in committed.glob(
        "entries/synth-mtwawinda/*seed-0*/*.json")))}  # fmt: skip
    expected = entries["madgwick-marg"]["summary"]["qad_mean_deg"] - entries["mahony-imu"]["summary"]["qad_mean_deg"]
    assert d["difference_deg"] == pytest.approx(expected, abs=1e-9)
    assert (d["a_origin"], d["b_origin"]) == ("reference board", "reference board") and d["ci95"] is not None
    assert not (isolated_home / "results").exists() or not any((isolated_home / "results").rglob("*.json"))
