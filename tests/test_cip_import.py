"""The CIP importer on small raw trees built from known motion (tests/cip_fixtures.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from cip_fixtures import build_cip_fixture, write_hipose_npz

from imubench import metrics
from imubench import rotations as rot
from imubench.data import splits as splitdefs
from imubench.data.dataset import Dataset
from imubench.data.importers import cip, cip_raw
from imubench.data.importers.cip import CIPFormatError, import_cip

pytest.importorskip("openpyxl")

TRIM = 300  # 5 s calibration window at 60 Hz


@pytest.fixture(autouse=True)
def _home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IMUBENCH_HOME", str(tmp_path / "home"))


@pytest.fixture(scope="module")
def ergo(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("ergo")
    fx = build_cip_fixture(root / "CIP", "ergowear", n_subjects=3, temperature=True, seed=1)
    rep = import_cip("ergowear", root / "CIP", dest=root / "out" / "cip-ergowear.h5", progress=False)
    return fx, rep


@pytest.fixture(scope="module")
def mtw(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("mtw")
    fx = build_cip_fixture(root / "CIP", "mtwawinda", n_subjects=3, seed=2)
    rep = import_cip("mtwawinda", root / "CIP", dest=root / "out" / "cip-mtwawinda.h5", progress=False)
    return fx, rep


def _integrate(q0: np.ndarray, gyr: np.ndarray, fs: float) -> np.ndarray:
    """Trapezoidal body-rate integration from ``q0`` (the readings are instantaneous rates)."""
    out = [q0]
    for k in range(1, len(gyr)):
        out.append(rot.multiply(out[-1], rot.from_rotvec(0.5 * (gyr[k - 1] + gyr[k]) / fs)))
    return np.array(out)


def _check_recovery(fx, rep) -> None:
    ds = Dataset(rep.dest)
    assert sorted(ds.trial_ids) == sorted(fx.truth)
    assert ds.fs == 60.0
    for tid in ds.trial_ids:
        tr = ds.trial(tid)
        truth = fx.truth[tid].quat[TRIM : TRIM + tr.n_samples]
        assert abs(tr.n_samples - (len(fx.truth[tid].quat) - TRIM)) <= 1
        err = metrics.qad(tr.quat, truth, degrees=True)
        assert err.mean() < 1.0, (tid, err.mean())
        q = tr.quat.astype(np.float64)
        # Readings agree with the reference: acc is the specific force, mag points north, gyro integrates.
        acc_err = np.linalg.norm(tr.acc - rot.rotate_inverse(q, [0.0, 0.0, 1.0]), axis=-1)
        assert acc_err.mean() < 0.02
        assert np.allclose(np.linalg.norm(tr.mag, axis=-1).mean(), 1.0, atol=0.02)
        mw = rot.rotate(q, tr.mag)
        assert np.degrees(np.abs(np.arctan2(mw[..., 1], mw[..., 0]))).mean() < 1.0
        drift = metrics.qad(_integrate(q[0], tr.gyr.astype(np.float64), tr.fs), q, degrees=True)
        assert drift.mean() < 1.0 and drift.max() < 3.0, (tid, drift.mean(), drift.max())
        # At the start of the trimmed data the body still rests in N-pose: the pelvis reads +1 g up.
        assert np.allclose(tr.acc[:30, 0].mean(axis=0), [0.0, 0.0, 1.0], atol=0.02)


def test_ergowear_raw_import_recovers_known_orientations(ergo) -> None:
    fx, rep = ergo
    assert rep.route == "raw" and not rep.skipped
    _check_recovery(fx, rep)
    info = {t["trial"]: t for t in rep.imported}
    assert all(t["missing_values"] > 0 for t in info.values())  # the fixture lost packets and values
    assert all(abs(t["fs_raw"] - 100.0) < 0.5 for t in info.values())


def test_mtw_raw_import_with_s2s_json_recovers_known_orientations(mtw) -> None:
    fx, rep = mtw
    assert rep.route == "raw" and not rep.skipped
    assert all(t["s2s"] == "optim" for t in rep.imported)
    _check_recovery(fx, rep)


def test_mtw_without_s2s_json_uses_static_calibration(tmp_path: Path) -> None:
    fx = build_cip_fixture(tmp_path / "CIP", "mtwawinda", n_subjects=1, sequences=("task",), s2s_json=False)
    rep = import_cip("mtwawinda", fx.path, progress=False)
    assert [t["s2s"] for t in rep.imported] == ["static"]
    assert any("static" in n for n in rep.notes)
    _check_recovery(fx, rep)


def test_splits_follow_v1_and_train_keeps_only_train_sequences(ergo, mtw) -> None:
    for kind, (_fx, rep) in (("ergowear", ergo), ("mtwawinda", mtw)):
        ds = Dataset(rep.dest)
        lists = splitdefs.splits_for(kind)
        for split, ids in ds.splits.items():
            for tid in ids:
                tr = ds.trial(tid)
                assert tr.subject in lists[split]
                if split == "train":
                    assert tr.sequence in splitdefs.TRAIN_SEQUENCES
        # Calibration trials stay in val/test; the train subject's calibration trial is in no split.
        assert any("calibration" in t for t in ds.splits["val"] + ds.splits["test"])
        assert rep.unassigned() == [t for t in ds.trial_ids if "calibration" in t and
                                    ds.trial(t).subject in lists["train"]]  # fmt: skip
        saved = json.loads(Path(rep.dest).with_suffix(".import-report.json").read_text())
        assert saved["sha256"] == ds.sha256 and len(saved["imported"]) == len(ds.trial_ids)


def test_npz_route_gives_the_same_dataset_as_raw(ergo, tmp_path: Path) -> None:
    fx, rep_raw = ergo
    npz = write_hipose_npz(tmp_path / "ErgowearDataset.npz", "ergowear", fx.truth)
    rep = import_cip("ergowear", npz, dest=tmp_path / "npz.h5", progress=False)
    assert rep.route == "npz"
    raw, via_npz = Dataset(rep_raw.dest), Dataset(rep.dest)
    assert via_npz.splits == raw.splits and via_npz.segments == raw.segments
    for tid in raw.trial_ids:
        a, b = raw.trial(tid), via_npz.trial(tid)
        n = min(a.n_samples, b.n_samples)
        assert abs(a.n_samples - b.n_samples) <= 1
        assert metrics.qad(a.quat[:n], b.quat[:n], degrees=True).mean() < 1.0
        assert np.abs(a.acc[:n] - b.acc[:n]).mean() < 0.02  # same sign: specific force
        assert np.abs(a.mag[:n] - b.mag[:n]).mean() < 0.02
        assert np.abs(a.gyr[:n] - b.gyr[:n]).mean() < 0.02


def test_npz_folder_is_found_and_load_dataset_resolves_catalog_path(ergo, tmp_path: Path) -> None:
    import imubench.data.catalog as catalog

    fx, _ = ergo
    folder = tmp_path / "parsed"
    folder.mkdir()
    write_hipose_npz(folder / "ErgowearDataset.npz", "ergowear", fx.truth)
    rep = import_cip("cip-ergowear", folder, progress=False)
    assert Path(rep.dest) == catalog.dataset_path("cip-ergowear")
    ds = catalog.load_dataset("cip-ergowear")
    assert ds.name == "cip-ergowear" and len(ds.segments) == 9 and sorted(ds.trial_ids) == sorted(fx.truth)


# --------------------------------------------------------------------------------------------- malformed


@pytest.fixture(scope="module")
def small_trees(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("small")
    return {
        kind: build_cip_fixture(root / kind, kind, n_subjects=1, sequences=("task", "random"), seed=5).path
        for kind in ("ergowear", "mtwawinda")
    }


def _task_dir(tree: Path) -> Path:
    return next(p for p in tree.rglob("*_task_rep1") if p.is_dir())


def _corrupt_ergo_columns(d: Path) -> str:
    f = d / "3.txt"
    lines = f.read_text().splitlines()
    lines[2] = lines[2] + ",1.0"
    f.write_text("\n".join(lines) + "\n")
    return "3.txt: line 3 has"


def _corrupt_ergo_timestamps(d: Path) -> str:
    f = d / "5.txt"
    rows = [r.split(",") for r in f.read_text().splitlines()]
    rows[4][-1], rows[5][-1] = rows[5][-1], rows[4][-1]
    f.write_text("\n".join(",".join(r) for r in rows) + "\n")
    return "5.txt: line 6: timestamp"


def _truncate_ergo(d: Path) -> str:
    f = d / "10.txt"
    text = f.read_text()
    f.write_text(text[: len(text) // 2 + 7])
    return "10.txt: line"


def _remove_xlsx(d: Path) -> str:
    for p in d.glob("*.xlsx"):
        p.unlink()
    return "no Xsens MVN ground-truth .xlsx"


def _unknown_sensor(d: Path) -> str:
    f = next(d.glob("*_00b45c2d.csv"))
    f.rename(d / f.name.replace("00b45c2d", "00b45c32"))
    return "unknown sensor ID '00B45C32'"


def _disjoint_ranges(d: Path) -> str:
    f = next(d.glob("*_00b45c24.csv"))
    lines = f.read_text().splitlines()
    out = []
    for line in lines:
        if line[0].isdigit():
            c, rest = line.split(";", 1)
            line = f"{(int(c) + 30000) % 65536};{rest}"
        out.append(line)
    f.write_text("\n".join(out) + "\n")
    return "disjoint packet ranges"


def _truncate_mtw(d: Path) -> str:
    f = next(d.glob("*_00b45c30.csv"))
    text = f.read_text()
    f.write_text(text[: len(text) - 40])
    return "00b45c30.csv: data row"


def _wrong_mtw_columns(d: Path) -> str:
    f = next(d.glob("*_00b45c26.csv"))
    lines = f.read_text().splitlines()
    lines[10] = lines[10] + ";0.5"
    f.write_text("\n".join(lines) + "\n")
    return "00b45c26.csv: data row 6"


@pytest.mark.parametrize(
    ("kind", "corrupt"),
    [
        ("ergowear", _corrupt_ergo_columns),
        ("ergowear", _corrupt_ergo_timestamps),
        ("ergowear", _truncate_ergo),
        ("ergowear", _remove_xlsx),
        ("mtwawinda", _unknown_sensor),
        ("mtwawinda", _disjoint_ranges),
        ("mtwawinda", _truncate_mtw),
        ("mtwawinda", _wrong_mtw_columns),
        ("mtwawinda", _remove_xlsx),
    ],
)
def test_malformed_trial_is_skipped_with_a_reason_naming_the_file(small_trees, tmp_path, kind, corrupt) -> None:
    tree = shutil.copytree(small_trees[kind], tmp_path / "tree")
    bad = _task_dir(tree)
    expected = corrupt(bad)
    rep = import_cip(kind, tree, dest=tmp_path / "out.h5", progress=False)
    assert [t["trial"] for t in rep.imported] == [bad.name.replace("_task_", "_random_")]
    assert len(rep.skipped) == 1 and rep.skipped[0]["trial"] == bad.name
    reason = rep.skipped[0]["reason"]
    assert str(bad) in reason and expected in reason, reason
    # The parser itself raises a CIPFormatError naming the same problem.
    with pytest.raises(CIPFormatError, match="|".join(["expected", "no Xsens", "truncated"])):
        cip.process_raw_trial(next(cip_raw.iter_trial_dirs(bad.parent, kind)))


def test_non_monotonic_ergowear_timestamp_error_names_file_and_line(small_trees, tmp_path) -> None:
    tree = shutil.copytree(small_trees["ergowear"], tmp_path / "tree")
    bad = _task_dir(tree)
    _corrupt_ergo_timestamps(bad)
    with pytest.raises(CIPFormatError) as err:
        cip_raw.parse_ergowear_trial(bad)
    assert err.value.path == bad / "5.txt" and "strictly increasing" in str(err.value)


def test_interrupted_import_leaves_no_dataset(small_trees, tmp_path, monkeypatch) -> None:
    real = cip.process_raw_trial
    calls = []

    def flaky(ref, s2s_table=None):
        calls.append(ref)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(ref, s2s_table)

    monkeypatch.setattr(cip, "process_raw_trial", flaky)
    dest = tmp_path / "out" / "cip-ergowear.h5"
    with pytest.raises(KeyboardInterrupt):
        import_cip("ergowear", small_trees["ergowear"], dest=dest, progress=False)
    assert not dest.exists() and list(dest.parent.iterdir()) == []


def test_nothing_to_import_is_a_clear_error(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(CIPFormatError, match="no CIP trial folders"):
        import_cip("ergowear", tmp_path / "empty", progress=False)
    with pytest.raises(ValueError, match="unknown CIP kind"):
        import_cip("xsens", tmp_path / "empty", progress=False)


# --------------------------------------------------------------------------------------------- units


def test_unwrap_counter_handles_16_bit_wraps_and_rejects_going_back(tmp_path) -> None:
    c = np.array([65533, 65534, 65535, 0, 1, 3, 4])
    assert cip_raw.unwrap_counter(c, 1 << 16, tmp_path).tolist() == [65533, 65534, 65535, 65536, 65537, 65539, 65540]
    with pytest.raises(CIPFormatError, match="goes back from 10 to 7"):
        cip_raw.unwrap_counter(np.array([9, 10, 7, 8]), 1 << 16, tmp_path / "x.csv")


def test_s2s_json_errors_name_the_file(tmp_path) -> None:
    p = tmp_path / "s2s_calibration_optim.json"
    p.write_text(json.dumps({"subject01": {"00B45C99": [1, 0, 0, 0]}}))
    with pytest.raises(CIPFormatError, match="unknown sensor '00B45C99'") as err:
        cip.load_s2s_json(p)
    assert err.value.path == p
    p.write_text(json.dumps({"subject01": [[1, 0, 0, 0]] * 3}))
    with pytest.raises(CIPFormatError, match="17 quaternions"):
        cip.load_s2s_json(p)


def test_imported_fixture_works_with_env_and_a_registered_filter(ergo) -> None:
    """The imported data carries the suite's conventions: a stock MARG filter tracks the reference."""
    import gymnasium as gym

    import imubench
    from imubench.data.catalog import dataset_path
    from imubench.estimators import TrialSpec

    _fx, rep = ergo
    dest = dataset_path("cip-ergowear")  # under this test's IMUBENCH_HOME
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(rep.dest, dest)
    names = {e.name for e in imubench.list_estimators()}
    if "imubench/CIPErgowear-v0" not in gym.registry or "madgwick-marg" not in names:
        pytest.skip("env id or the madgwick-marg baseline is not registered in this checkout")
    tid = Dataset(dest).split("test")[0]
    env = gym.make("imubench/CIPErgowear-v0")
    obs, _ = env.reset(options={"trial": tid})
    assert obs["acc"].shape == (9, 3)
    tr = Dataset(dest).trial(tid)
    est = imubench.make_estimator("madgwick-marg")
    est.reset(TrialSpec(segments=tr.segments, fs=tr.fs, dataset="cip-ergowear"))
    q = est.estimate(tr.acc.astype(float), tr.gyr.astype(float), tr.mag.astype(float), 1.0 / tr.fs)
    assert metrics.qad(q, tr.quat, degrees=True).mean() < 5.0


@pytest.mark.parametrize("which", ["ergo", "mtw"])
def test_imported_fixture_runs_through_datasets_baselines_and_submit(which: str, request) -> None:
    """After import the real-data names work exactly like the synthetic ones: catalog, run-baselines, submit."""
    import json

    from typer.testing import CliRunner

    from imubench.cli import app
    from imubench.data.catalog import dataset_path, load_dataset
    from imubench.leaderboard import load_rows, submit
    from imubench.results import write_predictions
    from imubench.studies import suite

    _fx, rep = request.getfixturevalue(which)
    name = "cip-ergowear" if which == "ergo" else "cip-mtwawinda"
    dest = dataset_path(name)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(rep.dest, dest)
    listed = json.loads(CliRunner().invoke(app, ["datasets", "--format", "json"]).stdout)
    row = next(r for r in listed if r["name"] == name)
    assert row["present"] and row["sha256"] == Dataset(dest).sha256
    report = suite.run_baselines(datasets=[name], estimators=["madgwick-marg", "integral"], progress=False)
    assert report.ok and {r.name for r in report.results} == {"madgwick-marg", "integral"}
    assert all(r.qad_mean_deg < 10.0 for r in report.results)  # the fixture is clean: filters must track it
    # A hand-written predictions file (the reference itself) scores zero through submit.
    ds = load_dataset(name)
    arrays = {tid: ds.trial(tid).quat for tid in ds.split("test")}
    path = write_predictions(Path(rep.dest).parent / "oracle.h5", arrays, dataset=ds, split="test",
                             estimator={"name": "oracle", "version": "1"})  # fmt: skip
    outcome = submit(path, "oracle")
    assert outcome.created and outcome.result.qad_mean_deg < 0.01
    assert {r.name for r in load_rows(datasets=[name])} == {"madgwick-marg", "integral", "oracle"}
