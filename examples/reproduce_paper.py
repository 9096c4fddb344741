"""Reproduce the paper's classical-filter table on the simulated datasets, side by side with the paper.

Runs Mahony/Madgwick (with and without magnetometer, with rejection), the EKF and pure integration at
their registered defaults (the paper's ahrs defaults) on the test split of ``synth-ergowear`` and
``synth-mtwawinda`` (generated on first use) and writes a markdown table with our QAD mean ± std
(degrees), the paper's, the relative difference and the ordering checks, to a file and to stdout.

    python examples/reproduce_paper.py [--scale 1.0] [--seed 0 --seed 1] [--jobs 2] [--out reproduction.md]
                                       [--hardware noise-free]

The default scale is the suite's (1.0: the paper's sample counts and trial durations, which the filters'
drift depends on); a smaller scale is quicker but shortens every trial and so lowers the drift errors.
``--hardware noise-free`` runs the same motions with every hardware error off (generated once, ~1.4 GB):
the error each filter makes on the motion alone, which no hardware parameter can lower.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from imubench.data.catalog import HARDWARE_VARIANTS
from imubench.io import atomic_write_text
from imubench.studies.reproduce import format_reproduction, reproduce


def main(argv: list[str] | None = None) -> pd.DataFrame:
    """Parse the arguments, run the reproduction, write and print the table; returns the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default=None, help="dataset scale (default: the suite's default scale; 1.0 = paper)")
    ap.add_argument("--seed", type=int, action="append", help="dataset seed (repeat for several; default 0)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel worker processes")
    ap.add_argument("--out", type=Path, default=Path("reproduction.md"), help="markdown file to write")
    ap.add_argument(
        "--hardware",
        default="profile",
        choices=HARDWARE_VARIANTS,
        help="'noise-free': every sensor, mounting and field error off",
    )
    args = ap.parse_args(argv)
    df = reproduce(
        scale=args.scale, seeds=tuple(args.seed or (0,)), jobs=args.jobs, progress=False, hardware=args.hardware
    )
    text = format_reproduction(df)
    atomic_write_text(args.out, text + "\n")
    print(text)
    return df


if __name__ == "__main__":
    main()
