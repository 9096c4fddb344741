"""The Dask backend on a LocalCluster gives exactly the local result; a missing scheduler is a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_results import ToyTilt, make_toy_dataset

from imubench.harness import evaluate

distributed = pytest.importorskip("distributed", reason="the optional 'dask' extra is not installed")


def test_dask_equals_local(tmp_path: Path) -> None:
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=6)
    local = evaluate(ToyTilt(yaw_deg=5.0), ds, progress=False, out_dir=tmp_path / "local")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        remote = evaluate(ToyTilt(yaw_deg=5.0), ds, progress=False, out_dir=tmp_path / "dask", backend="dask",
                          scheduler=cl.scheduler_address)  # fmt: skip
    assert remote.provenance["predictions_sha256"] == local.provenance["predictions_sha256"]
    assert remote.per_trial == local.per_trial and remote.per_segment == local.per_segment
    assert remote.summary["qad_mean_deg"] == local.summary["qad_mean_deg"]


def test_dask_needs_a_scheduler(tmp_path: Path) -> None:
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=2)
    with pytest.raises(ValueError, match="scheduler=ADDRESS"):
        evaluate(ToyTilt(), ds, progress=False, backend="dask", out_dir=tmp_path)
