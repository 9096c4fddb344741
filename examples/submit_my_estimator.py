"""Register your estimator, evaluate it, submit it, read the leaderboard and compare with madgwick-marg.

Run it with ``python examples/submit_my_estimator.py [SCALE]`` (default ``small``: the small synthetic
MTw Awinda dataset, generated under ``$IMUBENCH_HOME`` on first use). Steps:

1. import ``examples/my_estimator.py`` by path, which registers ``example-gyro-triad``;
2. ``imubench.evaluate`` it on the test split: a result JSON and a predictions HDF5 file are written;
3. ``submit`` the predictions file: the suite re-scores it itself and writes a leaderboard entry;
4. print the leaderboard of that dataset;
5. evaluate ``madgwick-marg`` and compare the two with a paired bootstrap over trials.

Conventions: quaternions ``(w, x, y, z)`` rotating segment to the NWU world; errors in degrees.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import imubench
from imubench import leaderboard
from imubench.leaderboard import compare

HERE = Path(__file__).resolve().parent
DATASET = "synth-mtwawinda"


def load_my_estimator() -> Any:
    """Import ``examples/my_estimator.py`` as a module (its decorator registers ``example-gyro-triad``)."""
    path = HERE / "my_estimator.py"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: this example builds on the estimator written there")
    if "my_estimator" in sys.modules:
        return sys.modules["my_estimator"]
    spec = importlib.util.spec_from_file_location("my_estimator", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["my_estimator"] = module
    spec.loader.exec_module(module)
    return module


def main(scale: str | float = "small", name: str = "my-gyro-triad", progress: bool = False) -> compare.Comparison:
    """Run the whole submit workflow on ``DATASET`` at ``scale``; returns the comparison with madgwick-marg."""
    load_my_estimator()
    dataset = imubench.load_dataset(DATASET, scale=scale)

    mine = imubench.evaluate("example-gyro-triad", dataset, split="test", progress=progress)
    print(f"evaluated: QAD {mine.qad_mean_deg:.2f} ± {mine.qad_std_deg:.2f} deg -> {mine.files['result']}")

    # The leaderboard never takes these numbers: submit re-scores the predictions file itself.
    meta = {"version": "0.1", "family": "user", "description": "TRIAD start + gyroscope integration",
            "trained_on": []}  # fmt: skip
    outcome = leaderboard.submit(mine.files["predictions"], name, meta=meta)
    print(f"submitted {name}: {outcome.path} ({'new entry' if outcome.created else 'already there'})")

    print(leaderboard.leaderboard(dataset=DATASET))

    imubench.evaluate("madgwick-marg", dataset, split="test", progress=progress)
    result = compare.compare(outcome.path, "madgwick-marg", dataset=DATASET)
    print(compare.format_comparison(result))
    return result


if __name__ == "__main__":
    main(*sys.argv[1:2])
