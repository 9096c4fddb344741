"""Maintainer diagnostic: how fast the simulated trials move, by kind of trial, beside real hand-moved IMUs (BROAD).

    python tools/motion_intensity.py [synth-ergowear synth-mtwawinda] [--split test] [--broad ../shared/data/broad]

Per dataset and kind of trial (the test split by default): the mean angular rate ``|w|`` (rad/s) of the fastest
segment and of all segments, its 95th percentile, and the mean linear acceleration ``| |a| - g |`` (m/s²) of the
fastest segment. Then the same figures for BROAD's undisturbed trials (one IMU moved by hand, optical ground truth;
the samples its ``movement`` mask keeps), when the folder is there. BROAD's fast rotation and fast combined trials
are about as vigorous as a person moves a sensor by hand. They anchor what real fast movement looks like; they are
not CIP's random trials, which no one here has.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from imubench.data.synth.sensors import G  # the standard gravity the simulated readings are scaled by

BROAD_TRIALS = ("02_undisturbed_slow_rotation_B.hdf5", "07_undisturbed_fast_rotation_B.hdf5",
                "09_undisturbed_fast_rotation_with_breaks_B.hdf5", "16_undisturbed_fast_translation_B.hdf5",
                "21_undisturbed_fast_combined.mat")  # fmt: skip


def _row(label: str, rate: np.ndarray, linear: np.ndarray) -> str:
    """``rate`` ``(N, S)`` rad/s, ``linear`` ``(N, S)`` m/s², pooled over samples."""
    mean = rate.mean(0)
    fastest = int(mean.argmax())
    return (f"{label:44s} |w| fastest {mean[fastest]:5.2f} (p95 {np.percentile(rate[:, fastest], 95):5.2f}), "
            f"all {mean.mean():5.2f} rad/s; linear acc fastest {linear.mean(0).max():5.2f} m/s2")  # fmt: skip


def synthetic(name: str, split: str) -> None:
    import imubench

    ds = imubench.load_dataset(name, generate=False)
    by_kind: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for tid in ds.split(split):
        tr = ds.trial(tid)
        acc = np.asarray(tr.acc, np.float64)
        # The simulated garment's accelerometer reads in g after its N-pose normalisation, MTw's in m/s².
        unit = G if np.median(np.linalg.norm(acc, axis=-1)) < 2.0 else 1.0
        rates, linear = by_kind.setdefault(tr.sequence, ([], []))
        rates.append(np.linalg.norm(tr.gyr, axis=-1))
        linear.append(np.abs(np.linalg.norm(acc * unit, axis=-1) - G))
    for kind, (rates, linear) in by_kind.items():
        print(_row(f"{name} {kind}", np.concatenate(rates), np.concatenate(linear)))


def broad(folder: Path) -> None:
    import h5py
    import scipy.io

    for name in BROAD_TRIALS:
        path = folder / name
        if path.suffix == ".mat":
            d = scipy.io.loadmat(path)
            gyr, acc, keep = d["imu_gyr"], d["imu_acc"], d["movement"].ravel().astype(bool)
        else:
            with h5py.File(path, "r") as f:
                gyr, acc, keep = f["imu_gyr"][()], f["imu_acc"][()], f["movement"][()].astype(bool)
        rate = np.linalg.norm(gyr[keep], axis=-1)[:, None]
        linear = np.abs(np.linalg.norm(acc[keep], axis=-1) - G)[:, None]
        print(_row(f"BROAD {path.stem}", rate, linear))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("datasets", nargs="*", default=["synth-ergowear", "synth-mtwawinda"])
    parser.add_argument("--split", default="test")
    parser.add_argument("--broad", type=Path, default=Path(__file__).resolve().parents[2] / "shared/data/broad")
    args = parser.parse_args(argv)
    for name in args.datasets:
        synthetic(name, args.split)
    if args.broad.is_dir():
        broad(args.broad)
    else:
        print(f"BROAD trials not found at {args.broad} (--broad FOLDER): real anchors left out")


if __name__ == "__main__":
    main()
