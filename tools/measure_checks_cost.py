"""The extra cost of the whole-trial causality checks and of per-trial hash verification, at full scale.

Not part of pytest (it evaluates a filter twice over a full-scale test split)::

    python tools/measure_checks_cost.py synth-mtwawinda madgwick-marg --both

Prints JSON: the time to read the test split with and without hash verification, and the evaluation wall
time and compute with the checks on and off (``--both``: on, off, on, off, so warm-up does not favour either).
"""

import json
import shutil
import sys
import tempfile
import time

from imubench.data import load_dataset
from imubench.data.format import read_trial
from imubench.harness import evaluate

name = sys.argv[1] if len(sys.argv) > 1 else "synth-ergowear"
est = sys.argv[2] if len(sys.argv) > 2 else "madgwick-marg"
ds = load_dataset(name, generate=False)
out = {"dataset": name, "estimator": est, "sha256": ds.sha256[:12], "scale": ds.scale}
ids = ds.split("test")
scratch = tempfile.mkdtemp(prefix="imubench-measure-")  # result files of the runs, removed at the end
for verify in (False, True):
    t0 = time.perf_counter()
    for tid in ids:
        read_trial(ds.path, tid, ds.segments, verify_hash=verify)
    out[f"read_test_split_s_verify_{verify}"] = time.perf_counter() - t0
for check in (True, False, True, False) if "--both" in sys.argv else (False, True):
    t0 = time.perf_counter()
    r = evaluate(est, ds, split="test", jobs=1, stream_check=check, progress=False, cache=False, out_dir=scratch)
    out.setdefault(f"evaluate_wall_s_check_{check}", []).append(round(time.perf_counter() - t0, 2))
    out[f"jobs_compute_s_check_{check}"] = r.timing["jobs_compute_s"]
    if check:
        out["prefix"] = r.provenance["stream_check"]["prefix"]
        out["stream_samples"] = r.provenance["stream_check"].get("n_samples")
    out[f"qad_mean_check_{check}"] = r.summary["qad_mean_deg"]
print(json.dumps(out, indent=1))
shutil.rmtree(scratch, ignore_errors=True)
