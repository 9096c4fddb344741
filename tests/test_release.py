"""Dataset releases (issue 13): one identity on every machine, fingerprints within tolerance, the ideal variant,
short trials that are the opening of the full ones, and reference vs local leaderboard rows."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from imubench import leaderboard as lb
from imubench.data import release, synth
from imubench.data.dataset import Dataset
from imubench.data.synth.generate import SMALL_SCALE

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ergo_small() -> Dataset:
    from imubench.data import load_dataset

    return load_dataset("synth-mtwawinda", scale="small")  # the session's small dataset (shared, read only)


def _few_trials(path: Path, hardware: str, n: int = 4) -> Dataset:
    """A dataset of the first ``n`` test trials of the small MTw set in variant ``hardware`` (fast)."""
    from imubench.data.format import DatasetMeta, DatasetWriter
    from imubench.data.synth.generate import _context, variant_profile
    from imubench.data.synth.population import trial_plans
    from imubench.data.synth.simulate import simulate_trial

    ctx = _context("mtwawinda", variant_profile("synth-mtwawinda", hardware), 0)
    plans = [p for p in trial_plans("mtwawinda", 0) if p.split == "test"][:n]
    trials = [simulate_trial(ctx, p, 0.02) for p in plans]
    meta = DatasetMeta(name="synth-mtwawinda", version="x", fs=60.0, segments=trials[0].segments,
                       splits={"test": [t.id for t in trials]},
                       provenance={"source": "simulated", "scale": 0.02, "seed": 0,
                                   "profile": ctx.profile.to_dict()})  # fmt: skip
    with DatasetWriter(path, meta) as w:
        for t in trials:
            w.add(t)
    return Dataset(path)


@pytest.fixture()
def refs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Committed fingerprints redirected to a temporary folder."""
    monkeypatch.setattr(release, "RELEASES_DIR", tmp_path / "releases")
    return tmp_path / "releases"


def test_release_id_names_the_benchmark_not_the_bytes(ergo_small: Dataset) -> None:
    v = synth.generate.data_version(SMALL_SCALE)
    assert ergo_small.release == f"synth-mtwawinda@{v}:scale-{SMALL_SCALE:g}:seed-0:profile"
    assert release.release_id("broad", "1", sha256="ab" * 32) == f"broad@1:sha-{'ab' * 6}"
    # An entry written before releases existed gets the release its name, version, scale and seed imply.
    old = {"name": "synth-ergowear", "version": "1.5.0", "sha256": "79380d7e" * 8, "scale": 1.0, "seed": 0}
    assert release.release_of_record(old) == "synth-ergowear@1.5.0:scale-1:seed-0:profile"


def test_scale_one_files_keep_their_version_and_short_trials_get_the_new_one() -> None:
    # 1.6.0 changed only trials shorter than their plan and added `ideal`: the default files (and the weights
    # and leaderboard rows made on them) keep version 1.5.0 and their content hash.
    assert synth.generate.data_version(1.0) == "1.5.0" == synth.generate.data_version(2.0, "noise-free")
    assert synth.generate.data_version(0.1) == synth.GENERATOR_VERSION == synth.generate.data_version(1.0, "ideal")


def test_fingerprint_checks_exact_then_tolerance_then_mismatch(ergo_small: Dataset, refs: Path,
                                                               tmp_path: Path) -> None:  # fmt: skip
    assert release.check_release(ergo_small).status == release.UNREFERENCED
    release.write_reference(ergo_small, progress=False)
    assert release.check_release(ergo_small).status == release.IDENTICAL
    # Last-bit differences (what another CPU's float kernels give): within tolerance, not identical.
    ref = json.loads(release.reference_path(ergo_small.release).read_text())
    tid = next(iter(ref["trials"]))
    ref["sha256"] = "0" * 64
    ref["trials"][tid]["gyr"][0] += 3e-7
    release.reference_path(ergo_small.release).write_text(json.dumps(ref))
    check = release.check_release(ergo_small)
    assert check.status == release.MATCH and check.ok and 1e-7 < check.max_deviation < release.TOLERANCE
    # A different data set under the same release id is refused.
    ref["trials"][tid]["acc"][2] += 0.01
    release.reference_path(ergo_small.release).write_text(json.dumps(ref))
    check = release.check_release(ergo_small)
    assert check.status == release.MISMATCH and not check.ok and "acc" in check.describe()


def test_verify_catches_a_file_whose_data_was_changed(ergo_small: Dataset, refs: Path, tmp_path: Path) -> None:
    release.write_reference(ergo_small, progress=False)
    copy = tmp_path / "edited.h5"
    shutil.copy(ergo_small.path, copy)
    with h5py.File(copy, "r+") as f:
        g = f["trials"][next(iter(f["trials"]))]["acc"]
        a = g[()]
        a[0, 0, 0] += 0.5
        g[...] = a
    assert release.verify_dataset(Dataset(copy)).status == release.MISMATCH
    assert release.verify_dataset(ergo_small).status == release.IDENTICAL


_FP_SCRIPT = """
import json, sys
from imubench.data.synth.generate import _context
from imubench.data.synth.population import trial_plans
from imubench.data.synth.profiles import PROFILES
from imubench.data.synth.simulate import simulate_trial
from imubench.data.release import trial_fingerprint
ctx = _context("mtwawinda", PROFILES["synth-mtwawinda"], 0)
plans = trial_plans("mtwawinda", 0)[:3]
print(json.dumps({p.id: trial_fingerprint(simulate_trial(ctx, p, 0.01)) for p in plans}))
"""


def test_fingerprints_agree_across_cpu_feature_sets() -> None:
    """numpy's SIMD kernels round differently per CPU; disabling the widest ones reproduces another machine."""

    def run(disable: str | None) -> dict:
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        env.pop("NPY_DISABLE_CPU_FEATURES", None)
        if disable:
            env["NPY_DISABLE_CPU_FEATURES"] = disable
        out = subprocess.run([sys.executable, "-c", _FP_SCRIPT], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    import numpy as _np

    found = _np._core._multiarray_umath.__cpu_features__  # type: ignore[attr-defined]
    wide = [k for k in ("AVX512F", "AVX512_SKX", "AVX512_ICL", "AVX512_SPR", "X86_V4") if found.get(k)]
    a, b = run(None), run(",".join(wide) if wide else None)
    worst, where, problems = release.compare({"trials": a}, {"trials": b})
    assert not problems and worst <= release.TOLERANCE, (worst, where)


def test_ideal_readings_are_exactly_in_the_segment_frame(tmp_path: Path) -> None:
    from imubench.data.stats import error_floor

    ds = _few_trials(tmp_path / "i.h5", "ideal")
    assert ds.hardware == "ideal" and ds.release.endswith(":ideal")
    floor = error_floor(ds).median()
    assert floor["gyro_drift_deg"] < 1e-3 and floor["mag_spread_deg"] < 1e-3  # float32 precision
    assert floor["tilt_deg"] < 0.5  # only the sensor's lever arm on the segment remains
    nf = _few_trials(tmp_path / "n.h5", "noise-free")
    nff = error_floor(nf).median()
    assert nff["tilt_deg"] > 5 * floor["tilt_deg"] and nff["gyro_drift_deg"] > 100 * floor["gyro_drift_deg"]


def test_short_trials_are_the_opening_of_the_full_movement() -> None:
    """Shorter, not faster: a small-scale trial records the first seconds of the same movement."""
    from imubench.data.synth.generate import _context
    from imubench.data.synth.population import trial_plans
    from imubench.data.synth.profiles import PROFILES
    from imubench.data.synth.simulate import simulate_trial

    ctx = _context("mtwawinda", PROFILES["synth-mtwawinda"], 0)
    plan = next(p for p in trial_plans("mtwawinda", 0) if p.sequence == "circuit")
    short, longer = simulate_trial(ctx, plan, SMALL_SCALE), simulate_trial(ctx, plan, 0.05)
    n = short.n_samples
    assert longer.n_samples > n
    np.testing.assert_allclose(short.quat, longer.quat[:n], atol=2e-6)
    np.testing.assert_allclose(short.pos, longer.pos[:n], atol=2e-6)
    acc = np.linalg.norm(short.acc, axis=-1)
    assert acc.max() < 0.9 * PROFILES["synth-mtwawinda"].acc_range_g  # no saturation at the trial's end
    pelvis = short.segments.index("pelvis")
    assert np.sqrt(np.mean((acc[:, pelvis] - 1.0) ** 2)) < 1.0


def _entry(ds: Dataset, name: str, yaw: float, tmp: Path) -> dict:
    from test_results import ToyTilt  # a real result on a real dataset, renamed

    from imubench.harness import evaluate

    d = evaluate(ToyTilt(yaw_deg=yaw), ds, progress=False, out_dir=tmp).to_dict()
    d["estimator"]["name"] = name
    return d


def test_reference_and_local_rows_share_one_release_table(ergo_small: Dataset, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    ref, local = tmp_path / "ref", tmp_path / "local"
    monkeypatch.setenv(lb.REFERENCE_ENV_VAR, str(ref))
    monkeypatch.setenv(lb.ENV_VAR, str(local))
    a = _entry(ergo_small, "mine", 0.0, tmp_path)
    b = _entry(ergo_small, "theirs", 60.0, tmp_path)
    # The committed row was computed on another CPU: other content hash, same release.
    b["dataset"]["sha256"] = "f" * 64
    lb.write_entry(b, directory=ref)
    lb.write_entry(a)  # the local board
    rows = lb.load_rows(datasets=["synth-mtwawinda"])
    assert {(r.name, r.board, r.rank) for r in rows} == {("mine", "local", 1), ("theirs", "reference", 2)}
    assert len({r.release for r in rows}) == 1
    md = lb.leaderboard()
    assert md.count("## synth-mtwawinda") == 1 and "mine *(local)*" in md and "theirs *(local)*" not in md
    # A file that does not match its release's fingerprint is ranked apart, with its hash in the title.
    c = _entry(ergo_small, "odd", 0.0, tmp_path)
    c["dataset"]["release_check"] = {"status": release.MISMATCH}
    c["dataset"]["sha256"] = "e" * 64
    lb.write_entry(c)
    rows = lb.load_rows(datasets=["synth-mtwawinda"])
    odd = next(r for r in rows if r.name == "odd")
    assert odd.rank == 1 and not odd.release_ok and odd.release.endswith(":sha-" + "e" * 12)
    assert sorted(r.rank for r in rows if r.release_ok) == [1, 2]
    assert "does not match the release fingerprint" in lb.leaderboard()
    assert lb.load_rows(local=False)[0].name == "theirs"


def test_baselines_are_data_driven_and_include_vqf() -> None:
    from imubench.studies.suite import baseline_names

    names = baseline_names()
    assert {"vqf-9d", "vqf-6d", "madgwick-marg", "integral"} <= set(names)
    assert "riann" not in names  # an optional, slow peer: evaluated on request


def test_regenerated_reference_entries_replace_the_old_layout(ergo_small: Dataset, tmp_path: Path) -> None:
    board = tmp_path / "board"
    d = _entry(ergo_small, "filt", 0.0, tmp_path)
    old = board / "entries" / d["dataset"]["name"] / f"1.5.0-{d['dataset']['sha256'][:12]}" / "filt__1.json"
    old.parent.mkdir(parents=True)
    old.write_text(json.dumps({**d, "entry": {"kind": "baseline"}}))  # an entry in the pre-release layout
    assert len(lb.load_rows(board)) == 1  # still read: a release change does not orphan it
    new = lb.write_entry(d, directory=board)
    assert lb.prune_superseded([new], directory=board) == [old]
    assert not old.exists() and new.exists() and len(lb.load_rows(board)) == 1


def test_the_reference_boards_own_page_shows_reference_rows(ergo_small: Dataset, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    ref = tmp_path / "ref"
    monkeypatch.setenv(lb.REFERENCE_ENV_VAR, str(ref))
    lb.write_entry(_entry(ergo_small, "filt", 0.0, tmp_path), directory=ref)
    assert {r.board for r in lb.load_rows(ref)} == {lb.REFERENCE}
    page = lb.write_markdown(ref).read_text()
    assert "filt" in page and "*(local)*" not in page


def test_rewriting_a_reference_from_another_cpus_file_keeps_the_committed_numbers(ergo_small: Dataset,
                                                                                  refs: Path) -> None:  # fmt: skip
    release.write_reference(ergo_small, progress=False)
    ref = json.loads(release.reference_path(ergo_small.release).read_text())
    tid = next(iter(ref["trials"]))
    ref["sha256"] = "0" * 64  # as if committed from another CPU, whose last bits differ
    ref["trials"][tid]["gyr"][0] += 3e-7
    release.reference_path(ergo_small.release).write_text(json.dumps(ref))
    release.write_reference(ergo_small, progress=False)
    again = json.loads(release.reference_path(ergo_small.release).read_text())
    assert again["sha256"] == "0" * 64 and again["trials"][tid]["gyr"][0] == ref["trials"][tid]["gyr"][0]
    assert ergo_small.sha256 in again["known_sha256"]
    assert release.check_release(ergo_small).status == release.IDENTICAL
