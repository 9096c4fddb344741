"""Refit the shipped constant corrections of ``madgwick-*-const``: ``python -m baselines.cff.refit DATASET...``.

Writes ``baselines/corrections/<estimator>/<dataset>.json`` (or under ``--out``) and prints the training split's
mean QAD before and after the correction. A module of its own so that running it does not import the estimators
twice (as ``__main__`` and as :mod:`baselines.cff.const`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from baselines.cff.const import ESTIMATORS, SIDES, corrections_path, fit


def main(argv: list[str] | None = None) -> None:
    """Refit the shipped corrections: ``python -m baselines.cff.refit DATASET... [--estimator NAME]``."""
    from imubench.io import atomic_write_json

    p = argparse.ArgumentParser(description="Fit the constant corrections of madgwick-*-const on a training split.")
    p.add_argument("datasets", nargs="+")
    p.add_argument("--estimator", action="append", choices=sorted(ESTIMATORS), help="default: both")
    p.add_argument("--split", default="train")
    p.add_argument("--side", default="body", choices=SIDES)
    p.add_argument("--stride", type=int, default=10)
    p.add_argument("--out", type=Path, help="a folder to write into instead of the shipped corrections")
    a = p.parse_args(argv)
    for ds in a.datasets:
        for name in a.estimator or sorted(ESTIMATORS):
            doc = fit(name, ds, split=a.split, side=a.side, stride=a.stride)
            path = corrections_path(name, ds) if a.out is None else a.out / name / f"{ds}.json"
            atomic_write_json(path, doc)
            f = doc["fit"]
            print(f"{name} on {ds}:{a.split} ({a.side}): train mean QAD {f['train_qad_mean_deg_before']:.3f} -> "
                  f"{f['train_qad_mean_deg_after']:.3f} deg; wrote {path}")  # fmt: skip


if __name__ == "__main__":
    main()
