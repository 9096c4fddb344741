"""Generate a whole simulated dataset into the canonical HDF5 format, trial by trial (bounded memory)."""

from __future__ import annotations

import functools
from pathlib import Path

from imubench.data.format import DatasetMeta, DatasetWriter
from imubench.data.release import store_fingerprint, trial_fingerprint
from imubench.data.splits import SPLITS_V1, SPLITS_VERSION
from imubench.data.synth.population import TrialPlan, trial_plans
from imubench.data.synth.profiles import PROFILES, HardwareProfile
from imubench.data.synth.simulate import SimContext, simulate_trial
from imubench.data.trial import Trial
from imubench.errors import InputError

#: Version of the simulator; bump whenever the generated data changes for the same seed and scale.
GENERATOR_VERSION = "1.6.0"
#: The version a file records (and its release, :mod:`imubench.data.release`) is the last generator version
#: that changed the data it holds, so a bump that leaves some files bit-for-bit as they were does not orphan
#: their leaderboard rows or trained weights. 1.6.0 changed only trials shorter than their plan (scale < 1:
#: the opening seconds of the full movement instead of a compressed one) and added the ``ideal`` variant;
#: files at scale >= 1 of the ``profile`` and ``noise-free`` variants are unchanged since 1.5.0.
UNCHANGED_SINCE = {"profile": "1.5.0", "noise-free": "1.5.0"}

#: Default duration scale for both datasets. 1.0 gives the paper's sample counts and trial durations
#: (about 1.1M Ergowear and 0.74M MTw samples at 60 Hz, ~77 s per trial). Drift errors of the classical
#: filters grow with trial length, so only the paper's durations can reproduce its table (issue 8);
#: generating both takes a minute or two on 2 cores (trials are simulated in parallel workers).
DEFAULT_SCALE = 1.0
#: Trials simulated in parallel below this scale are not worth a worker pool's start-up (tests, "small").
PARALLEL_MIN_SCALE = 0.05
#: Scale of the ``"small"`` preset, for tests: every trial is only a few seconds long.
SMALL_SCALE = 0.005

FAMILIES = {"synth-ergowear": "ergowear", "synth-mtwawinda": "mtwawinda"}


def resolve_scale(scale: float | str | None) -> float:
    """Duration scale from a float (> 0), a numeric string, ``"small"`` or ``None`` (→ :data:`DEFAULT_SCALE`)."""
    if scale is None:
        return DEFAULT_SCALE
    if isinstance(scale, str):
        key = scale.strip().lower()
        if key == "small":
            return SMALL_SCALE
        if key == "default":
            return DEFAULT_SCALE
        try:
            scale = float(key)
        except ValueError:
            raise InputError(f"scale must be a positive number or 'small', got {scale!r}") from None
    value = float(scale)
    if not (value > 0 and value <= 10):
        raise InputError(f"scale must be in (0, 10] (1.0 = the paper's sample counts), got {scale!r}")
    return value


@functools.lru_cache(maxsize=4)
def _context(family: str, profile: HardwareProfile, seed: int) -> SimContext:
    """One simulation context per worker process and dataset (subjects are cached inside it)."""
    return SimContext(family, profile, seed)


def _simulate(family: str, profile: HardwareProfile, seed: int, plan: TrialPlan, scale: float) -> Trial:
    # Every random stream of a trial depends only on (seed, dataset, trial id), so the result is the same
    # whichever process simulates it and in whatever order.
    return simulate_trial(_context(family, profile, seed), plan, scale)


def data_version(scale: float, hardware: str = "profile") -> str:
    """The generator version recorded in a file of ``scale`` and ``hardware`` (see :data:`UNCHANGED_SINCE`)."""
    if scale >= 1.0 and hardware in UNCHANGED_SINCE:
        return UNCHANGED_SINCE[hardware]
    return GENERATOR_VERSION


def variant_profile(name: str, hardware: str = "profile") -> HardwareProfile:
    """The hardware profile of ``name``'s variant ``hardware`` (``profile``, ``noise-free`` or ``ideal``)."""
    base = PROFILES[name]
    if hardware == "profile":
        return base
    if hardware == "noise-free":
        return base.noise_free()
    if hardware == "ideal":
        return base.ideal()
    raise ValueError(f"unknown hardware variant {hardware!r}; expected 'profile', 'noise-free' or 'ideal'")


def _default_jobs(scale: float) -> int:
    if scale < PARALLEL_MIN_SCALE:
        return 1
    from imubench.sysinfo import available_cores

    return available_cores()


def generate_dataset(
    name: str,
    path: Path,
    *,
    scale: float | str = DEFAULT_SCALE,
    seed: int = 0,
    progress: bool = True,
    profile: HardwareProfile | None = None,
    jobs: int | None = None,
    hardware: str = "profile",
    splits: tuple[str, ...] | None = None,
) -> Path:
    """Simulate ``name`` ("synth-ergowear" or "synth-mtwawinda") and write it to ``path`` (HDF5, atomic).

    Trials are simulated by ``jobs`` worker processes (default: the available cores unless the scale is
    tiny), a few at a time, and written in plan order as they arrive, so memory stays bounded. The
    same ``seed`` and ``scale`` give identical content on one machine whatever ``jobs`` is (other CPUs may
    differ in last bits: :mod:`imubench.data.release`). ``hardware`` picks the variant
    (:func:`variant_profile`); ``profile`` overrides it (tests). The fingerprint is computed on the way and
    cached. ``splits`` (e.g. ``("test",)``) simulates only the trials of those splits (the other splits are
    empty and the file records ``splits_generated``); every trial is the same as in the whole file. Returns ``path``.
    """
    if name not in FAMILIES:
        raise InputError(f"unknown simulated dataset {name!r}; expected one of {sorted(FAMILIES)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    family = FAMILIES[name]
    s = resolve_scale(scale)
    prof = profile or variant_profile(name, hardware)
    version = data_version(s, hardware)
    plans = trial_plans(family, seed)
    only = None if splits is None else sorted(set(splits))
    if only is not None:
        if not only or set(only) - {"train", "val", "test"}:
            raise InputError(f"splits must be a non-empty subset of train, val, test; got {list(splits or ())!r}")
        plans = [p for p in plans if p.split in only]
    n_jobs = _default_jobs(s) if jobs is None else int(jobs)
    if n_jobs < 1:
        raise InputError(f"jobs must be a positive integer, got {jobs!r}")
    split_ids: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for p in plans:
        split_ids[p.split].append(p.id)
    from imubench.data.synth.body import SKELETONS

    meta = DatasetMeta(
        name=name,
        version=version,
        fs=60.0,
        segments=SKELETONS[family].segments,
        splits=split_ids,
        subject_splits={k: list(v) for k, v in SPLITS_V1[family].items()},
        provenance={
            "generator": "imubench.data.synth",
            "generator_version": version,
            "seed": seed,
            "scale": s,
            "splits_version": SPLITS_VERSION,
            "profile": prof.to_dict(),
            "source": "simulated",
            **({} if only is None else {"splits_generated": only}),
        },
    )
    it = plans
    bar = None
    if progress:
        from tqdm import tqdm

        if n_jobs == 1:
            bar = tqdm(plans, desc=f"generating {name}", unit="trial")
            it = bar
        else:
            bar = tqdm(total=len(plans), desc=f"generating {name}", unit="trial")
    path = Path(path)
    fingerprints = {}
    with DatasetWriter(path, meta) as writer:

        def add(trial: Trial) -> None:
            writer.add(trial)
            fingerprints[trial.id] = trial_fingerprint(trial)

        if n_jobs == 1:
            for plan in it:
                add(_simulate(family, prof, seed, plan, s))
        else:
            from joblib import Parallel, delayed

            # Trials come back in plan order as a stream while the workers go on (no barrier between chunks);
            # joblib dispatches only a few trials ahead, so memory stays bounded.
            par = Parallel(n_jobs=n_jobs, return_as="generator", pre_dispatch="3*n_jobs")
            for trial in par(delayed(_simulate)(family, prof, seed, p, s) for p in plans):
                add(trial)
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    from imubench.data.dataset import Dataset

    store_fingerprint(Dataset(path), fingerprints)
    return path


__all__ = [
    "DEFAULT_SCALE",
    "GENERATOR_VERSION",
    "SMALL_SCALE",
    "data_version",
    "generate_dataset",
    "resolve_scale",
    "variant_profile",
]
