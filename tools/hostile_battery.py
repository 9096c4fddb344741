"""A battery of broken and hostile command lines and files against the real ``imubench`` entry point.

Run it (not part of pytest; it generates a small dataset in a temporary home, about a minute)::

    python tools/hostile_battery.py [--json]

Every case runs in-process through :func:`imubench.cli.main` with a snapshot of every file of the data home
and the leaderboard before and after. Each case is classified: ``one-line`` (exit 2, one ``error:`` line, no
traceback), ``usage`` (click's own message for a malformed option or argument, exit 2), ``traceback`` (any
exception escaping ``main``), ``ok`` (exit 0), and ``changed`` (a rejected case that altered a byte on disk).
The figures of issues 12 and 30 come from here (``cases_iii``: fresh probes of issue 30's classes).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
import traceback
from pathlib import Path

import h5py
import numpy as np


def snapshot(*roots: Path) -> dict[str, bytes]:
    out = {}
    for root in roots:
        for p in sorted(root.rglob("*")):
            if p.is_file() and not p.name.endswith(".lock"):
                out[str(p)] = p.read_bytes()
    return out


def run(argv: list[str]) -> tuple[str, int, str]:
    from imubench.cli import main

    sys.argv = ["imubench", *argv]
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            main()
        code = 0
    except SystemExit as ex:
        code = int(ex.code or 0) if not isinstance(ex.code, str) else 2
    except BaseException:  # noqa: BLE001 - a traceback is what the battery counts
        return "traceback", -1, traceback.format_exc()
    text = err.getvalue()
    if "Traceback" in text:
        return "traceback", code, text
    if code == 0:
        return "ok", code, text
    # Progress bars (stderr, carriage returns) may precede the error; only real lines count.
    lines = [seg.strip() for ln in text.splitlines() for seg in ln.split("\r") if seg.strip()]
    errors = [ln[ln.index("error: ") :] for ln in lines if "error: " in ln]
    if code == 2 and len(errors) == 1:
        return "one-line", code, errors[0]
    if code == 2 and any(ln.startswith("Error: ") for ln in lines):  # click's usage error (bad option/argument)
        return "usage", code, next(ln for ln in lines if ln.startswith("Error: "))
    return "other", code, text


def files(tmp: Path) -> dict[str, Path]:
    """Hostile input files."""
    f: dict[str, Path] = {}
    f["random_h5"] = tmp / "random.h5"
    f["random_h5"].write_bytes(np.random.default_rng(0).bytes(10_000))
    f["empty"] = tmp / "empty.h5"
    f["empty"].write_bytes(b"")
    f["json_list_meta"] = tmp / "meta_list.json"
    f["json_list_meta"].write_text("[1, 2]")
    f["bad_meta"] = tmp / "meta_bad.json"
    f["bad_meta"].write_text(json.dumps({"trained_on": [{"a": 1}], "version": "1|x\n|y"}))
    f["not_json"] = tmp / "meta.json"
    f["not_json"].write_bytes(b"\xff\xfe{")
    f["no_trials"] = tmp / "no_trials.h5"
    with h5py.File(f["no_trials"], "w") as h:
        h.attrs["imubench_predictions"] = 1
    f["null_sha"] = tmp / "null_sha.h5"
    with h5py.File(f["null_sha"], "w") as h:
        h.attrs["imubench_predictions"] = 1
        h.attrs["dataset"] = json.dumps({"name": "synth-ergowear", "sha256": None, "scale": "small"})
        h.attrs["split"] = json.dumps({"name": "test"})
        h.create_group("trials")
    f["huge"] = tmp / "huge.h5"
    with h5py.File(f["huge"], "w") as h:
        h.attrs["imubench_predictions"] = 1
        h.attrs["dataset"] = json.dumps({"name": "synth-ergowear", "sha256": "0" * 64, "scale": "small", "seed": 0})
        h.attrs["split"] = json.dumps({"name": "test"})
        h.create_dataset("trials/x", shape=(2_000_000_000, 1, 4), dtype="f4", chunks=(1000, 1, 4))
    f["obj_npz"] = tmp / "ErgowearDataset.npz"
    np.savez(f["obj_npz"], imus_acc=np.array([{"a": 1}], dtype=object))
    f["junk_npz"] = tmp / "junk.npz"
    f["junk_npz"].write_bytes(b"PK\x03\x04" + b"\x00" * 100)
    f["broad_dir"] = tmp / "broad"
    f["broad_dir"].mkdir()
    (f["broad_dir"] / "01_random.hdf5").write_bytes(np.random.default_rng(1).bytes(5000))
    f["broad_zero"] = tmp / "broad_zero"
    f["broad_zero"].mkdir()
    with h5py.File(f["broad_zero"] / "01_zero.hdf5", "w") as h:
        for k in ("imu_acc", "imu_gyr", "imu_mag"):
            h[k] = np.ones((400, 3))
        h["opt_quat"] = np.zeros((400, 4))
        h["movement"] = np.ones(400)
    f["a_file"] = tmp / "a_file"
    f["a_file"].write_text("x")
    # Hardening III (issue 30): training run folders with nothing, a damaged or a non-file checkpoint.
    for name in ("run_empty", "run_random_ckpt", "run_dir_ckpt"):
        f[name] = tmp / name
        f[name].mkdir()
    (f["run_random_ckpt"] / "checkpoint.pt").write_bytes(np.random.default_rng(2).bytes(3000))
    (f["run_dir_ckpt"] / "checkpoint.pt").mkdir()
    return f


def cases(f: dict[str, Path]) -> list[tuple[str, list[str]]]:
    e, d, s = "madgwick-marg", ["-d", "synth-ergowear"], ["--scale", "small"]
    return [
        ("unknown estimator", ["evaluate", "madgwik-marg", *d, *s]),
        ("unknown dataset", ["evaluate", e, "-d", "synth-ergowaer", *s]),
        ("unknown split", ["evaluate", e, *d, *s, "--split", "tset"]),
        ("unknown parameter", ["evaluate", e, *d, *s, "-p", "bta=0.1"]),
        ("parameter of the wrong type", ["evaluate", e, *d, *s, "-p", "beta=[1,2]"]),
        ("malformed --param", ["evaluate", e, *d, *s, "-p", "beta"]),
        ("scale 0", ["evaluate", e, *d, "--scale", "0"]),
        ("scale negative", ["evaluate", e, *d, "--scale", "-1"]),
        ("scale nan", ["evaluate", e, *d, "--scale", "nan"]),
        ("scale huge", ["evaluate", e, *d, "--scale", "1e9"]),
        ("scale text", ["evaluate", e, *d, "--scale", "big"]),
        ("jobs 0", ["evaluate", e, *d, *s, "--jobs", "0"]),
        ("jobs -3", ["evaluate", e, *d, *s, "--jobs", "-3"]),
        ("unknown backend", ["evaluate", e, *d, *s, "--backend", "slurm"]),
        ("dask without scheduler", ["evaluate", e, *d, *s, "--backend", "dask"]),
        ("imported dataset absent", ["evaluate", e, "-d", "cip-ergowear"]),
        ("scale on a real dataset", ["evaluate", e, "-d", "broad", "--scale", "1"]),
        ("dataset path is garbage", ["evaluate", e, "-d", str(f["random_h5"])]),
        ("dataset path is empty", ["evaluate", e, "-d", str(f["empty"])]),
        ("tune unknown parameter", ["tune", e, *d, *s, "-g", "bta=0.01:0.1:3"]),
        ("tune malformed grid", ["tune", e, *d, *s, "-g", "beta"]),
        ("tune on test", ["tune", e, *d, *s, "--split", "test", "-g", "beta=0.01:0.1:2"]),
        ("tune empty grid values", ["tune", e, *d, *s, "-g", "beta=1:2:0"]),
        ("generate a real dataset", ["generate", "cip-ergowear"]),
        ("generate --force --jobs 0", ["generate", "synth-ergowear", *s, "--force", "--jobs", "0"]),
        ("generate negative seed", ["generate", "synth-ergowear", *s, "--force", "--seed", "-1"]),
        ("generate unknown hardware", ["generate", "synth-ergowear", *s, "--hardware", "clean"]),
        ("compare unknown names", ["compare", "nope-a", "nope-b"]),
        ("compare --n-boot 0", ["compare", "nope-a", "nope-b", "--n-boot", "0"]),
        ("submit missing file", ["submit", "/nonexistent/p.h5", "--name", "x"]),
        ("submit random bytes", ["submit", str(f["random_h5"]), "--name", "x"]),
        ("submit empty file", ["submit", str(f["empty"]), "--name", "x"]),
        ("submit a folder", ["submit", str(f["broad_dir"]), "--name", "x"]),
        ("submit no /trials", ["submit", str(f["no_trials"]), "--name", "x"]),
        ("submit null dataset hash", ["submit", str(f["null_sha"]), "--name", "x"]),
        ("submit 8 GB declared array", ["submit", str(f["huge"]), "--name", "x"]),
        ("submit bad name", ["submit", str(f["null_sha"]), "--name", "../../etc/x"]),
        ("submit 300-char name", ["submit", str(f["null_sha"]), "--name", "x" * 300]),
        ("submit meta a JSON list", ["submit", str(f["null_sha"]), "--name", "x", "--meta", str(f["json_list_meta"])]),
        ("submit meta forging rows", ["submit", str(f["null_sha"]), "--name", "x", "--meta", str(f["bad_meta"])]),
        ("submit meta not UTF-8", ["submit", str(f["null_sha"]), "--name", "x", "--meta", str(f["not_json"])]),
        ("submit meta missing", ["submit", str(f["null_sha"]), "--name", "x", "--meta", "/nonexistent.json"]),
        ("import pickled npz", ["import", "cip-ergowear", str(f["obj_npz"])]),
        ("import junk npz", ["import", "cip-ergowear", str(f["junk_npz"])]),
        ("import missing source", ["import", "cip-ergowear", "/nonexistent"]),
        ("import random BROAD file", ["import", "broad", str(f["broad_dir"])]),
        ("import zero BROAD reference", ["import", "broad", str(f["broad_zero"])]),
        ("import unknown dataset", ["import", "cip-ergowaer", str(f["broad_dir"])]),
        ("check unknown estimator", ["check", "madgwik"]),
        ("plot missing result", ["plot", "/nonexistent.json"]),
        ("plot a random file", ["plot", str(f["random_h5"])]),
        ("leaderboard unknown format", ["leaderboard", "--format", "xml"]),
        ("datasets --stats unknown", ["datasets", "--stats", "synth-ergowaer"]),
    ]


def cases_iii(f: dict[str, Path]) -> list[tuple[str, list[str]]]:
    """Fresh probes of the classes issue 30 found (its own reproductions are tests; these inputs are new)."""
    e, d, s = "madgwick-marg", ["-d", "synth-ergowear"], ["--scale", "small"]
    t = ["train", "lstm", *d, *s, "--epochs", "1"]
    return [
        ("boolean parameter not a boolean", ["evaluate", e, *d, *s, "-p", "broad_compat=nope"]),
        ("number parameter not a number", ["evaluate", e, *d, *s, "-p", "beta=fast"]),
        ("boolean of a learned estimator", ["evaluate", "lstm", *d, *s, "-p", "allow_other_dataset=perhaps"]),
        ("train hidden 0", [*t, "-p", "hidden=0"]),
        ("train layers -2", [*t, "-p", "layers=-2"]),
        ("train hidden 2.5", [*t, "-p", "hidden=2.5"]),
        ("train gate text", ["train", "comp-lstm", *d, *s, "-p", "gate=sometimes", "--dry-run"]),
        ("train micro-batch 0", [*t, "--micro-batch", "0"]),
        ("train micro-batch -7", [*t, "--micro-batch", "-7"]),
        ("resume with nothing to resume", [*t, "--resume", "--out", str(f["run_empty"])]),
        ("resume a random-bytes checkpoint", [*t, "--resume", "--out", str(f["run_random_ckpt"])]),
        ("resume a checkpoint that is a folder", [*t, "--resume", "--out", str(f["run_dir_ckpt"])]),
        ("start over a damaged run without --force", [*t, "--out", str(f["run_random_ckpt"])]),
        ("--resume with --force", [*t, "--resume", "--force", "--out", str(f["run_empty"])]),
        ("bench seconds inf", ["bench", "--seconds", "inf"]),
        ("bench 1 GHz", ["bench", "--fs", "1e9"]),
        ("animate dpi 10000", ["animate", "r.json", "--dpi", "10000"]),
        ("animate fps -1", ["animate", "r.json", "--fps", "-1"]),
        ("ablations unknown budget", ["study", "ablations", "--budget", "huge"]),
        ("reproduce unknown hardware", ["reproduce", "--hardware", "nope"]),
        ("reproduce negative seed", ["reproduce", "--seed", "-5"]),
        ("job timeout 0", ["evaluate", e, *d, *s, "--job-timeout", "0"]),
        ("job timeout nan", ["evaluate", e, *d, *s, "--job-timeout", "nan"]),
        ("compare unknown resampling", ["compare", "nope-a", "nope-b", "--resampling", "people"]),
    ]


def main() -> int:
    tmp = Path(tempfile.mkdtemp(prefix="imubench-battery-"))
    home, lb = tmp / "home", tmp / "lb"
    os.environ["IMUBENCH_HOME"] = str(home)
    os.environ["IMUBENCH_LEADERBOARD"] = str(lb)
    os.environ["IMUBENCH_REFERENCE_LEADERBOARD"] = ""
    from imubench.data import load_dataset
    from imubench.harness import evaluate
    from imubench.leaderboard import write_entry

    ds = load_dataset("synth-ergowear", scale="small")
    write_entry(evaluate("madgwick-marg", ds, progress=False), directory=lb)
    (tmp / "in").mkdir()
    f = files(tmp / "in")
    rows = []
    for label, argv in cases(f) + cases_iii(f):
        before = snapshot(home, lb)
        kind, code, text = run(argv)
        changed = snapshot(home, lb) != before
        rows.append(
            {
                "case": label,
                "outcome": kind,
                "exit": code,
                "changed_disk": changed,
                "message": text.strip().splitlines()[-1][:160] if text.strip() else "",
            }
        )
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("one-line", "usage", "traceback", "ok", "other")}
    counts["changed_disk"] = sum(r["changed_disk"] for r in rows)
    if "--json" in sys.argv:
        print(json.dumps({"counts": counts, "rows": rows}, indent=1))
    else:
        for r in rows:
            print(f"{r['outcome']:10s} {'CHANGED ' if r['changed_disk'] else ''}{r['case']}: {r['message']}")
        print(json.dumps({"cases": len(rows), **counts}))
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    return 0 if counts["traceback"] == 0 and counts["changed_disk"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
