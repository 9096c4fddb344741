"""Every "A beats B" the docs make, with three intervals side by side (markdown, reference board):

    python tools/fresh_claims.py [--n-boot 10000]

the trial-level and the subject-level 95 % interval on the fixed split (two test subjects), and the subject-level
interval on the fresh-subjects section (ten people: the test subjects of dataset seeds 1-5). Differences are
A − B in degrees (negative: A has the lower error). The figures in README.md, docs/learned.md and docs/cff.md that
say one estimator beats another come from here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from imubench.errors import ImubenchError
from imubench.leaderboard.compare import compare, movements_text

REFERENCE = Path(__file__).resolve().parents[1] / "leaderboard"
ERGO, MTW = "synth-ergowear", "synth-mtwawinda"

#: (A, B, dataset): the comparisons the docs state.
CLAIMS: list[tuple[str, str, str]] = [
    ("madgwick-marg-const", "madgwick-marg", MTW),
    ("madgwick-marg-const", "madgwick-marg", ERGO),
    ("lstm-mg-detach", "madgwick-marg", MTW),
    ("lstm-mg-detach", "madgwick-marg", ERGO),
    ("lstm-mg-detach", "madgwick-imu", ERGO),
    ("lstm-mg-detach", "madgwick-marg-const", MTW),
    ("lstm-mg-detach", "madgwick-imu-const", ERGO),
    ("tgcn-mg-detach", "madgwick-marg", MTW),
    ("lstm-mg-feedback", "madgwick-marg", MTW),
    ("lstm-mg-feedback", "madgwick-marg", ERGO),
    ("lstm-mg-feedback", "lstm-mg-detach", MTW),
    ("lstm-mg-feedback", "lstm-mg-detach", ERGO),
    ("tgcn-mg-feedback", "madgwick-marg", MTW),
    ("tgcn-mg-feedback", "madgwick-marg", ERGO),
    ("tgcn-mg-feedback", "madgwick-marg-const", MTW),
    ("tgcn-mg-feedback", "tgcn-mg-detach", MTW),
    ("lstm-mi-detach", "madgwick-imu", ERGO),
    ("lstm-mi-detach", "madgwick-imu-const", ERGO),
    ("lstm-mi-detach", "madgwick-marg", MTW),
    ("lstm-mi-detach", "madgwick-marg-const", MTW),
    ("madgwick-marg", "madgwick-imu", ERGO),
    ("madgwick-marg", "madgwick-imu", MTW),
    ("madgwick-marg-reject", "madgwick-marg", ERGO),
    ("integral", "madgwick-imu", MTW),
    ("lstm", "madgwick-imu", ERGO),
    ("lstm", "madgwick-marg", MTW),
    ("lstm", "gru", ERGO),
    ("lstm", "gru", MTW),
    ("tgcn", "lstm", ERGO),
    ("tgcn", "lstm", MTW),
    ("comp-lstm", "complementary", ERGO),
    ("comp-lstm", "complementary", MTW),
    ("comp-gru", "complementary", ERGO),
    ("comp-gru", "complementary", MTW),
    ("comp-tgcn", "complementary", ERGO),
    ("comp-tgcn", "complementary", MTW),
    ("comp-lstm", "lstm", ERGO),
    ("comp-lstm", "lstm", MTW),
]


#: (A, B, dataset, movement filter): the comparisons the docs make on some movement types (board section "By
#: movement type"; docs/learned.md, "Where the error is").
MOVEMENT_CLAIMS: list[tuple[str, str, str, dict[str, list[str]]]] = [
    ("lstm", "madgwick-imu", ERGO, {"skip_movements": ["random"]}),
    ("lstm", "madgwick-imu", ERGO, {"movements": ["random"]}),
    ("gru", "madgwick-imu", ERGO, {"skip_movements": ["random"]}),
    ("lstm", "madgwick-marg", MTW, {"skip_movements": ["random"]}),
]


def cell(a: str, b: str, dataset: str, n_boot: int, **kw: object) -> str:
    """``-1.13 [-1.24, -1.02]`` (``*`` when over fewer than 5 subjects), or why there is none."""
    try:
        c = compare(a, b, dataset=dataset, n_boot=n_boot, directory=REFERENCE, **kw)  # type: ignore[arg-type]
    except ImubenchError as err:
        return f"({str(err).splitlines()[0][:60]})"
    row = c.rows[0]
    if row["ci_low_deg"] is None:
        return f"{row['diff_deg']:+.2f} (no interval: {c.note})"
    star = " *" if c.note else ""
    return f"{row['diff_deg']:+.2f} [{row['ci_low_deg']:+.2f}, {row['ci_high_deg']:+.2f}]{star}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n-boot", type=int, default=10_000)
    args = parser.parse_args()
    print("| A − B | dataset | fixed split, trials | fixed split, 2 subjects | fresh subjects (10) |")
    print("|---|---|---|---|---|")
    for a, b, dataset in CLAIMS:
        trial = cell(a, b, dataset, args.n_boot, resampling="trial")
        subject = cell(a, b, dataset, args.n_boot)
        fresh = cell(a, b, dataset, args.n_boot, section="fresh-subjects")
        print(f"| `{a}` − `{b}` | {dataset.removeprefix('synth-')} | {trial} | {subject} | {fresh} |")
    print("\n| A − B (movements) | dataset | fixed split, trials | fixed split, 2 subjects | fresh subjects (10) |")
    print("|---|---|---|---|---|")
    for a, b, dataset, which in MOVEMENT_CLAIMS:
        trial = cell(a, b, dataset, args.n_boot, resampling="trial", **which)
        subject = cell(a, b, dataset, args.n_boot, **which)
        fresh = cell(a, b, dataset, args.n_boot, section="fresh-subjects", **which)
        label = movements_text(which.get("movements", ()), which.get("skip_movements", ()))
        print(f"| `{a}` − `{b}` ({label}) | {dataset.removeprefix('synth-')} | {trial} | {subject} | {fresh} |")


if __name__ == "__main__":
    main()
