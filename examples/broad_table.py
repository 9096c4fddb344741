"""Every classical baseline on the real BROAD trials, in BROAD's own metric.

Imports BROAD from a folder of its trial files (default: ``../shared/data/broad``) into the data home,
then prints per-trial RMS total/heading/inclination errors (degrees, over the movement mask) and their
mean, including the two `broad_compat` reproductions of BROAD's published Madgwick and Mahony numbers,
and the paper's Mahony without its integral term.

    python examples/broad_table.py [PATH_TO_BROAD_FILES]
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from imubench.data.catalog import dataset_path
from imubench.data.dataset import Dataset
from imubench.data.importers.broad import import_broad
from imubench.estimators import list_estimators
from imubench.studies.tune import evaluate_split

DEFAULT_SOURCE = Path(__file__).resolve().parents[2] / "shared" / "data" / "broad"

REPRODUCTIONS = [
    ("madgwick-marg broad_compat beta=0.12", "madgwick-marg", {"beta": 0.12, "broad_compat": True}),
    ("mahony-marg broad_compat kp=0.74 ki=0.0012", "mahony-marg", {"kp": 0.74, "ki": 0.0012, "broad_compat": True}),
    ("madgwick-marg beta=0.12", "madgwick-marg", {"beta": 0.12}),
    # The paper's Mahony (ahrs defaults kp=1, ki=0.3) without its integral term: the heading drift that
    # `mahony-imu` shows on the fast trials comes from the integral (see docs/calibration.md).
    ("mahony-imu ki=0", "mahony-imu", {"ki": 0.0}),
]


def main(argv: list[str] | None = None) -> pd.DataFrame:
    args = sys.argv[1:] if argv is None else argv
    source = Path(args[0]) if args else DEFAULT_SOURCE
    path = dataset_path("broad")
    if not path.exists() and not source.is_dir():
        # BROAD is public (CC BY 4.0); say where to get it instead of a traceback.
        sys.exit(
            f"no BROAD trial files at {source}: download BROAD (https://github.com/dlaidig/broad, its "
            "data_hdf5 folder of *.hdf5 trials, CC BY 4.0) and run: python examples/broad_table.py PATH_TO_FILES"
        )
    ds = Dataset(path if path.exists() else import_broad(source, progress=False))
    runs = REPRODUCTIONS + [(i.name, i.name, {}) for i in list_estimators() if i.family in ("classical", "peer")]
    rows = []
    for label, name, params in runs:
        df = evaluate_split(name, params, ds, "test")
        cells = {
            str(r.trial)[:2]: f"{r.total_rmse_deg:.3f}/{r.heading_rmse_deg:.3f}/{r.inclination_rmse_deg:.3f}"
            for r in df.itertuples()
        }
        m = df[["total_rmse_deg", "heading_rmse_deg", "inclination_rmse_deg"]].mean()
        cells["mean"] = "/".join(f"{v:.3f}" for v in m)
        rows.append({"estimator (total/heading/inclination RMSE, deg)": label, **cells})
    table = pd.DataFrame(rows)
    print(table.to_markdown(index=False))
    return table


if __name__ == "__main__":
    main()
