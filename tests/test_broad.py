"""BROAD import (frames, units, mask) and reproduction of BROAD's published per-trial numbers."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

import baselines  # noqa: F401
from imubench import rotations as rot
from imubench.data.importers.broad import (
    G0,
    BroadFormatError,
    broad_rmse,
    enu_to_nwu,
    find_trials,
    import_broad,
    read_broad_file,
)
from imubench.estimators import TrialSpec, make_estimator

METRICS = ("total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg")


@pytest.fixture(scope="module")
def broad_ds(broad_dir: Path, tmp_path_factory: pytest.TempPathFactory):
    from imubench.data.dataset import Dataset

    return Dataset(import_broad(broad_dir, tmp_path_factory.mktemp("broad") / "broad.h5", progress=False))


def _published(broad_dir: Path, algo: str) -> dict:
    path = broad_dir / "published_results" / f"results_{algo}_average_rmse.json"
    return json.loads(path.read_text())["trials"]


def test_enu_to_nwu_maps_axes() -> None:
    # A sensor aligned with ENU (x east, y north) seen in NWU: its x axis points west's opposite (-y).
    q = enu_to_nwu(np.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(rot.rotate(q, [1.0, 0, 0]), [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(rot.rotate(q, [0, 1.0, 0]), [1, 0, 0], atol=1e-12)
    assert np.all(np.isnan(enu_to_nwu(np.full((2, 4), np.nan))))


def test_import_converts_frames_units_and_mask(broad_ds, broad_dir: Path) -> None:
    assert broad_ds.name == "broad"
    assert set(broad_ds.splits) == {"test"}
    assert len(broad_ds.split("test")) == len(find_trials(broad_dir)) == 10
    assert broad_ds.fs == pytest.approx(2000 / 7)
    tr = broad_ds.trial("02_undisturbed_slow_rotation_B")
    raw = read_broad_file(broad_dir / "02_undisturbed_slow_rotation_B.hdf5")
    np.testing.assert_allclose(tr.acc[:, 0], raw.acc / G0, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(tr.mask, raw.movement)
    np.testing.assert_array_equal(np.isnan(tr.quat[:, 0, 0]), np.isnan(raw.quat_enu[:, 0]))
    q = tr.quat[:, 0].astype(np.float64)
    rest = ~tr.mask & np.isfinite(q[:, 0])
    up = np.median(rot.rotate(q[rest], tr.acc[rest, 0]), axis=0)
    field = np.median(rot.rotate(q[rest], tr.mag[rest, 0]), axis=0)
    # Resting acc rotated into the world is +z (about 1 g), the horizontal field points north (+x).
    np.testing.assert_allclose(up, [0, 0, 1.0], atol=0.01)
    assert field[0] > 0.3 and abs(field[1]) < 0.02 and field[2] < -0.8
    assert np.median(np.linalg.norm(tr.mag[:, 0], axis=-1)) == pytest.approx(1.0, abs=1e-6)


def test_mat_and_hdf5_read_alike(broad_dir: Path) -> None:
    pytest.importorskip("scipy")
    rec = read_broad_file(broad_dir / "21_undisturbed_fast_combined.mat")
    assert rec.movement.dtype == bool and rec.movement.ndim == 1
    assert rec.acc.shape == (rec.movement.size, 3) and rec.fs == pytest.approx(2000 / 7)


def test_bad_broad_files_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "01_fake.hdf5"
    with h5py.File(bad, "w") as f:
        f["imu_acc"] = np.zeros((5, 3))
    with pytest.raises(BroadFormatError, match="missing dataset"):
        read_broad_file(bad)
    with pytest.raises(FileNotFoundError, match="no BROAD trial"):
        find_trials(_empty(tmp_path))


def _empty(tmp: Path) -> Path:
    d = tmp / "empty"
    d.mkdir()
    (d / "results_madgwick.mat").write_bytes(b"")
    return d


def _run(ds, name: str, **params) -> dict[str, dict[str, float]]:
    out = {}
    for tid in ds.split("test"):
        tr = ds.trial(tid)
        est = make_estimator(name, **params)
        est.reset(TrialSpec(tr.segments, tr.fs, "broad"))
        out[tid] = broad_rmse(est.estimate(tr.acc, tr.gyr, tr.mag, tr.dt()), tr.quat, tr.mask)
    return out


def test_madgwick_broad_compat_reproduces_published(broad_ds, broad_dir: Path) -> None:
    pub = _published(broad_dir, "madgwick")
    got = _run(broad_ds, "madgwick-marg", beta=0.12, broad_compat=True)
    for tid, r in got.items():
        for k in METRICS:
            assert abs(r[k] - pub[tid]["tagp_parameters"][k]) <= 0.01, (tid, k, r[k])


def test_mahony_broad_compat_reproduces_published(broad_ds, broad_dir: Path) -> None:
    pub = _published(broad_dir, "mahony")
    got = _run(broad_ds, "mahony-marg", kp=0.74, ki=0.0012, broad_compat=True)
    for tid, r in got.items():
        for k in METRICS:
            assert abs(r[k] - pub[tid]["tagp_parameters"][k]) <= 0.05, (tid, k, r[k])


def test_correct_madgwick_is_not_the_published_variant(broad_ds, broad_dir: Path) -> None:
    pub = _published(broad_dir, "madgwick")
    got = _run(broad_ds, "madgwick-marg", beta=0.12)
    diffs = [abs(r["total_rmse_deg"] - pub[t]["tagp_parameters"]["total_rmse_deg"]) for t, r in got.items()]
    assert max(diffs) > 0.05
