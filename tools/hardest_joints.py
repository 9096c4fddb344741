"""Which joints are hardest: joint-angle QAD (deg) per parent→child joint and estimator, from stored results.

Reads ``per_joint`` of the board's entries (no rerun) and prints one markdown table per dataset, joints
sorted by their mean over the chosen estimators (hardest first)::

    python tools/hardest_joints.py                       # leaderboard/entries, seed-0 release, default rows
    python tools/hardest_joints.py -e ring=/tmp/ring.json  # add a result file under a column name
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ("madgwick-marg", "madgwick-imu", "vqf-9d", "vqf-6d", "lstm-mg-detach", "lstm", "tgcn")
DATASETS = ("synth-mtwawinda", "synth-ergowear")


def _entry(dataset: str, name: str, release: str) -> dict[str, Any] | None:
    """The stored result of ``name`` on ``dataset``'s ``release`` folder, or None."""
    found = sorted((ROOT / "leaderboard" / "entries" / dataset / release).glob(f"{name}__*.json"))
    return json.loads(found[-1].read_text()) if found else None


def table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown: one row per joint (hardest first by the row mean), one column per estimator, plus the pooled
    ``joint_qad_mean_deg`` as the last row."""
    names = list(results)
    cells: dict[str, dict[str, float]] = {}
    for name, res in results.items():
        for j in res.get("per_joint", []):
            cells.setdefault(f"{j['parent']}→{j['child']}", {})[name] = float(j["qad_mean_deg"])
    order = sorted(cells, key=lambda k: -sum(cells[k].values()) / len(cells[k]))
    lines = ["| joint | " + " | ".join(f"`{n}`" for n in names) + " |", "|---" * (len(names) + 1) + "|"]
    for k in order:
        lines.append(f"| {k} | " + " | ".join(f"{cells[k][n]:.1f}" if n in cells[k] else "–" for n in names) + " |")
    pooled = [f"{results[n]['summary'].get('joint_qad_mean_deg', float('nan')):.1f}" for n in names]
    lines.append("| **all joints** | " + " | ".join(pooled) + " |")
    return "\n".join(lines)


def main() -> None:
    """Print the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", "--names", nargs="*", default=list(DEFAULT))
    ap.add_argument("--release", default="1.5.0_scale-1_seed-0_profile")
    ap.add_argument("-e", "--extra", nargs="*", default=[], help="NAME=RESULT.json (dataset read from the file)")
    args = ap.parse_args()
    extra = [(n, json.loads(Path(p).read_text())) for n, p in (e.split("=", 1) for e in args.extra)]
    for ds in DATASETS:
        results = {n: r for n in args.names if (r := _entry(ds, n, args.release)) is not None}
        results.update({n: r for n, r in extra if r.get("dataset", {}).get("name", r.get("dataset")) == ds})
        if results:
            print(f"### {ds}\n\n{table(results)}\n")


if __name__ == "__main__":
    main()
