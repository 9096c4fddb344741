"""Make a 500-entry leaderboard from the committed one, to measure the site's size and render time.

    python tools/site_board500.py /tmp/lb500
    IMUBENCH_LEADERBOARD=/tmp/lb500 imubench leaderboard --format html --out /tmp/site500 --no-stats

Each of the committed entries (real per-trial and per-segment tables, 51 or 41 trials, 9 or 17 segments)
is copied under new names with scores shifted, cycling through the DESIGN's families, so the board has 500
rows in the committed releases. Scores are made up: this is for measuring, never for a real board.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from imubench import leaderboard as lb

FAMILIES = ("classical", "peer", "model-free", "hybrid-complementary", "hybrid-cff", "user")


def main(out: str, n: int = 500) -> None:
    src = sorted((Path(__file__).resolve().parents[1] / "leaderboard" / "entries").glob("*/*/*.json"))
    for i in range(n):
        d = json.loads(src[i % len(src)].read_text())
        d["estimator"] |= {"name": f"{d['estimator']['name']}-{i:03d}", "family": FAMILIES[i % len(FAMILIES)]}
        d["summary"]["qad_mean_deg"] += (i * 7919 % 1000) / 100
        if i % 10 == 0:
            d["summary"]["latency_ms_median"] = None  # like a submission
        d["provenance"]["predictions_sha256"] = f"{i:064x}"
        lb.write_entry(d, kind="submission" if i % 10 == 0 else "baseline", directory=out)
    print(f"{n} entries in {out}")


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:3]))
