"""The training-subjects curve: a learned estimator's weights trained on more simulated subjects, scored on the fixed
test split and on the fresh subjects (ten people, seeds 1-5), beside a reference row (markdown):

    python tools/subjects_curve.py MODEL DATASET WEIGHTS.pt [WEIGHTS.pt ...] [--against madgwick-marg-const]

Each weights file's provenance says how many training subjects it saw (``training.extra_training``). Checkpoints
were chosen on validation; the test and fresh figures are reported, never used to choose. The difference to
``--against`` (its committed reference entries) is paired over the same trials, with the subject-level interval.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from imubench.data import load_dataset
from imubench.data.release import FRESH_SEEDS
from imubench.harness import evaluate
from imubench.leaderboard.fresh import fresh_pair, pooled_entry
from imubench.leaderboard.rows import trial_arrays
from imubench.results.uncertainty import difference_interval, mean_interval

REFERENCE = Path(__file__).resolve().parents[1] / "leaderboard"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("model")
    parser.add_argument("dataset")
    parser.add_argument("weights", nargs="+", type=Path)
    parser.add_argument("--against", default="madgwick-marg-const")
    args = parser.parse_args()
    _, against = fresh_pair(args.against, args.against, args.dataset, REFERENCE)
    trials = [t["trial"] for t in against["per_trial"]]
    b_values, _, _ = trial_arrays(against, trials)  # type: ignore[misc]
    print(
        f"| training subjects | optimizer steps | best val QAD (°) | fixed test QAD (°) | fresh subjects QAD (°) "
        f"[95 % CI] | fresh − `{args.against}` [95 % CI] |"
    )
    print("|---|---|---|---|---|---|")
    base_subjects = load_dataset(args.dataset).split_summary()["train"]["subjects"]
    for weights in args.weights:
        prov = json.loads(weights.with_suffix(".json").read_text())
        t = prov["training"]
        extra = t.get("extra_training") or {}
        n = base_subjects + int(extra.get("n_subjects") or 0)
        params = {"weights": str(weights)}
        fixed = evaluate(args.model, args.dataset, params=params, progress=False, stream_check=False, jobs=2,
                         out_dir=weights.parent / "report-test")  # fmt: skip
        parts = [evaluate(args.model, load_dataset(args.dataset, seed=k, split_only="test"), params=params,
                          progress=False, stream_check=False, jobs=2, out_dir=weights.parent / f"report-fresh-{k}"
                          ).to_dict() for k in FRESH_SEEDS]  # fmt: skip
        pooled = pooled_entry(parts)
        values, w, subjects = trial_arrays(pooled, trials)  # type: ignore[misc]
        own = mean_interval(values, w, subjects)
        diff = difference_interval(values, b_values, w, subjects)
        print(f"| {n} | {t['optimizer_steps']} | {t['best_val_qad_deg']:.2f} | "
              f"{fixed.summary['qad_mean_deg']:.2f} | {own.estimate:.2f} [{own.low:.2f}, {own.high:.2f}] | "
              f"{diff.estimate:+.2f} [{diff.low:+.2f}, {diff.high:+.2f}] |")  # fmt: skip


if __name__ == "__main__":
    main()
