"""Generated datasets: structure of the paper's split table, determinism, canonical content."""

from collections import Counter

import numpy as np
import pytest

from imubench.data.format import read_meta, read_trial, trial_hash, verify
from imubench.data.splits import SPLITS_V1, TRAIN_SEQUENCES
from imubench.data.synth import DEFAULT_SCALE, generate_dataset, resolve_scale
from imubench.data.synth.population import PAPER_TRIALS, trial_plans
from imubench.data.synth.profiles import MTW_AWINDA, PROFILES
from imubench.data.synth.simulate import SimContext, simulate_trial


@pytest.fixture(scope="module")
def mtw_small(tmp_path_factory):
    path = tmp_path_factory.mktemp("synth") / "mtw.h5"
    return generate_dataset("synth-mtwawinda", path, scale="small", seed=0, progress=False)


@pytest.mark.parametrize("family", ["ergowear", "mtwawinda"])
def test_trial_plans_match_the_paper_split_table(family):
    plans = trial_plans(family, seed=0)
    counts = Counter(p.split for p in plans)
    assert dict(counts) == PAPER_TRIALS[family]
    for split, subjects in SPLITS_V1[family].items():
        assert {p.subject for p in plans if p.split == split} == set(subjects)
    assert {p.sequence for p in plans if p.split == "train"} == set(TRAIN_SEQUENCES)
    has_validation = any(p.sequence == "validation" for p in plans)
    assert has_validation == (family == "ergowear")
    assert len({p.id for p in plans}) == len(plans)
    # At scale 1 the samples per split (60 Hz, after the N-pose) are the paper's to within 1 %.
    from imubench.data.synth.population import PAPER_SAMPLES

    for split, target in PAPER_SAMPLES[family].items():
        total = 60.0 * sum(p.duration for p in plans if p.split == split)
        assert abs(total / target - 1) < 0.01


def test_subject_lists_are_disjoint_and_sized_as_the_paper():
    sizes = {"ergowear": (15, 4, 2), "mtwawinda": (7, 1, 2)}
    for family, (ntr, nva, nte) in sizes.items():
        sp = SPLITS_V1[family]
        assert (len(sp["train"]), len(sp["val"]), len(sp["test"])) == (ntr, nva, nte)
        assert len(set(sp["train"]) | set(sp["val"]) | set(sp["test"])) == ntr + nva + nte


def test_generated_file_has_the_structure_and_valid_trials(mtw_small):
    meta = read_meta(mtw_small)
    assert meta.fs == 60.0 and len(meta.segments) == 17
    assert {k: len(v) for k, v in meta.splits.items()} == PAPER_TRIALS["mtwawinda"]
    assert meta.provenance["profile"]["name"] == MTW_AWINDA.name
    assert meta.provenance["scale"] == resolve_scale("small")
    tr = read_trial(mtw_small, meta.splits["test"][0])
    assert tr.acc.shape == (tr.n_samples, 17, 3) and tr.n_samples >= 100
    assert np.allclose(np.linalg.norm(tr.quat, axis=-1), 1.0, atol=1e-5)
    # Calibrated units: ~1 g of specific force on average, magnetometer of order 1.
    assert 0.8 < np.linalg.norm(tr.acc, axis=-1).mean() < 1.3
    assert 0.7 < np.median(np.linalg.norm(tr.mag, axis=-1)) < 1.3
    assert verify(mtw_small) == meta.content_sha256


def test_same_seed_same_hash_different_seed_different(mtw_small, tmp_path):
    again = generate_dataset("synth-mtwawinda", tmp_path / "again.h5", scale="small", seed=0, progress=False)
    assert read_meta(again).content_sha256 == read_meta(mtw_small).content_sha256
    plan = trial_plans("ergowear", 0)[0]
    a = simulate_trial(SimContext("ergowear", PROFILES["synth-ergowear"], 0), plan, 0.01)
    b = simulate_trial(SimContext("ergowear", PROFILES["synth-ergowear"], 1), plan, 0.01)
    assert trial_hash(a) != trial_hash(b)


def test_ergowear_pipeline_output_is_segment_aligned():
    # With a noise-free garment the static s2s maps the sensors' 90°-rotated mountings into the segment
    # frames: right after the N-pose the calibrated acc points along the reference 'up' in each segment.
    prof = PROFILES["synth-ergowear"].noise_free()
    plan = next(p for p in trial_plans("ergowear", 0) if p.sequence == "calibration")
    tr = simulate_trial(SimContext("ergowear", prof, 0), plan, 0.05)
    from imubench import rotations as rot

    up_seg = rot.rotate_inverse(tr.quat[0].astype(float), [0.0, 0.0, 1.0])
    a = tr.acc[0] / np.linalg.norm(tr.acc[0], axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.sum(a * up_seg, -1), -1, 1)))
    # What remains is the subject's own N-pose deviation (a few degrees per joint, summed down the arm).
    assert ang.max() < 15.0 and np.median(ang) < 7.0


def test_resolve_scale():
    assert resolve_scale(None) == DEFAULT_SCALE
    assert resolve_scale("small") < 0.05 and resolve_scale("0.5") == 0.5
    for bad in ("tiny", -1.0, 0.0):
        with pytest.raises(ValueError, match="scale"):
            resolve_scale(bad)
    with pytest.raises(ValueError, match="unknown simulated dataset"):
        generate_dataset("synth-foo", "x.h5", scale="small")


def test_parallel_generation_gives_the_same_content(mtw_small, tmp_path):
    # Per-trial random streams: two worker processes write exactly what one process writes.
    par = generate_dataset("synth-mtwawinda", tmp_path / "par.h5", scale="small", seed=0, progress=False, jobs=2)
    assert read_meta(par).content_sha256 == read_meta(mtw_small).content_sha256


def test_noise_free_variant_is_its_own_file_with_every_hardware_error_off():
    from imubench.data.catalog import dataset_path, load_dataset
    from imubench.harness import evaluate

    plain = dataset_path("synth-mtwawinda", "small", 0)
    clean = dataset_path("synth-mtwawinda", "small", 0, hardware="noise-free")
    assert clean != plain and clean.parent == plain.parent and "noise-free" in clean.name
    with pytest.raises(ValueError, match="unknown hardware variant 'clean'"):
        dataset_path("synth-mtwawinda", "small", 0, hardware="clean")
    with pytest.raises(ValueError, match="real recordings"):
        dataset_path("broad", hardware="noise-free")
    ds = load_dataset("synth-mtwawinda", scale="small", seed=0, hardware="noise-free")
    prof = read_meta(ds.path).provenance["profile"]
    assert prof["name"].endswith("-noise-free")
    assert prof["gyr_bias_dps"] == 0.0 and prof["mount_deg"] == 0.0 and prof["field"]["n_room"] == 0
    # Same subjects and motions: the trial ids and lengths match the profile dataset's.
    noisy = load_dataset("synth-mtwawinda", scale="small", seed=0)
    assert ds.split("test") == noisy.split("test")
    assert [t.n_samples for t in ds.trials("test")] == [t.n_samples for t in noisy.trials("test")]
    # Without gyro bias, noise and mounting offsets, pure integration is clearly more accurate on the same
    # motions (what is left is the subjects' own N-pose deviating from the ideal one the s2s assumes).
    err = {
        name: evaluate("integral", d, jobs=1, progress=False).summary["qad_mean_deg"]
        for name, d in (("clean", ds), ("noisy", noisy))
    }
    assert err["clean"] < err["noisy"] - 1.0, err
