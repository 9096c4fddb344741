"""Evaluate your own estimator, submit it, rank it among the baselines and compare it with madgwick-marg.

Run it with ``python examples/submit_my_estimator.py [SCALE]`` (default ``0.1``: synthetic MTw Awinda trials a
tenth of the full length, generated under ``$IMUBENCH_HOME`` on first use; the baselines take about two minutes
on two cores the first time and are cached after). Scale ``small`` is for tests only: its trials are two seconds
long, where pure gyroscope integration ties every filter, so a ranking there says nothing. Steps:

1. ``imubench.evaluate`` the class written in ``examples/my_estimator.py``, named by its file
   (``path/to/file.py:Class``; the file registers it as ``example-gyro-triad``): a result JSON and a predictions
   HDF5 file are written;
2. ``submit`` the predictions file: the suite re-scores it itself and writes a leaderboard entry, keeping the
   latency that ``evaluate`` measured;
3. run the baselines on the same dataset release (``imubench run-baselines --scale 0.1 -d synth-mtwawinda``);
4. print that release's board, with your row ranked among the baselines;
5. compare your row with madgwick-marg (paired bootstrap over subjects).

The command-line equivalent of steps 1-4 is one line, which writes your row as a local entry beside the
baselines' (``-e`` takes a registered name or ``path/to/file.py:Class``)::

    imubench run-baselines --scale 0.1 -d synth-mtwawinda -e examples/my_estimator.py:GyroTriad -e madgwick-marg

Conventions: quaternions ``(w, x, y, z)`` rotating segment to the NWU world; errors in degrees.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import imubench
from imubench import leaderboard
from imubench.leaderboard import compare
from imubench.studies.suite import run_baselines

HERE = Path(__file__).resolve().parent
DATASET = "synth-mtwawinda"
MY_ESTIMATOR = f"{HERE / 'my_estimator.py'}:GyroTriad"  # gymnasium's entry-point convention: file:Class


def main(scale: str | float = 0.1, name: str = "my-gyro-triad", progress: bool = False,
         baselines: Sequence[str] | None = None) -> compare.Comparison:  # fmt: skip
    """The submit workflow on ``DATASET`` at ``scale`` against ``baselines`` (default: every baseline); returns
    the comparison with madgwick-marg."""
    scale = float(scale) if scale != "small" else scale
    dataset = imubench.load_dataset(DATASET, scale=scale)

    mine = imubench.evaluate(MY_ESTIMATOR, dataset, split="test", progress=progress)
    print(f"evaluated {mine.name}: QAD {mine.qad_mean_deg:.2f} ± {mine.qad_std_deg:.2f} deg -> {mine.files['result']}")

    # The leaderboard never takes these numbers: submit re-scores the predictions file itself.
    meta = {"version": "0.1", "family": "user", "description": "TRIAD start + gyroscope integration",
            "trained_on": []}  # fmt: skip
    outcome = leaderboard.submit(mine.files["predictions"], name, meta=meta)
    print(f"submitted {name}: {outcome.path} ({'new entry' if outcome.created else 'already there'})")
    for note in outcome.notes:
        print(f"  note: {note}")

    names = list(baselines) if baselines is not None else None
    report = run_baselines(datasets=[DATASET], scale=scale, estimators=names, progress=progress)
    print(f"baselines: {len(report.results)} rows ({report.n_cached} of {report.n_jobs} jobs from the cache)")

    rows = leaderboard.load_rows(datasets=[DATASET])
    (row,) = [r for r in rows if r.name == name and r.version == "0.1" and r.release]
    release = [r for r in rows if r.release == row.release]
    print(f"\n{name}: rank {row.rank} of {len(release)} rows in release {row.release} (group {row.rank_group}: "
          "rows whose intervals overlap)\n")  # fmt: skip
    print(leaderboard.format_table(release))

    result = compare.compare(outcome.path, "madgwick-marg", dataset=DATASET)
    print("\n" + compare.format_comparison(result))
    return result


if __name__ == "__main__":
    main(*sys.argv[1:2])
