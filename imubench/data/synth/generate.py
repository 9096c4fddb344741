"""Generate a whole simulated dataset into the canonical HDF5 format, trial by trial (bounded memory)."""

from __future__ import annotations

from pathlib import Path

from imubench.data.format import DatasetMeta, DatasetWriter
from imubench.data.splits import SPLITS_V1, SPLITS_VERSION
from imubench.data.synth.population import trial_plans
from imubench.data.synth.profiles import PROFILES, HardwareProfile
from imubench.data.synth.simulate import SimContext, simulate_trial

#: Version of the simulator; bump whenever the generated data changes for the same seed and scale.
GENERATOR_VERSION = "1.1.0"

#: Default duration scale for both datasets. 0.1 keeps 10 % of the paper's samples (about 111k Ergowear and
#: 74k MTw samples at 60 Hz), so generating both takes well under a minute on 2 cores and a classical
#: baseline run over both test splits stays quick, while every trial type, subject and split is present.
DEFAULT_SCALE = 0.1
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
            raise ValueError(f"scale must be a positive number or 'small', got {scale!r}") from None
    value = float(scale)
    if not (value > 0 and value <= 10):
        raise ValueError(f"scale must be in (0, 10] (1.0 = the paper's sample counts), got {scale!r}")
    return value


def generate_dataset(name: str, path: Path, *, scale: float | str = DEFAULT_SCALE, seed: int = 0,
                     progress: bool = True, profile: HardwareProfile | None = None) -> Path:
    """Simulate ``name`` ("synth-ergowear" or "synth-mtwawinda") and write it to ``path`` (HDF5, atomic).

    Trials are simulated and written one at a time, so memory stays bounded. The same ``seed`` and
    ``scale`` give identical content and content hash. ``profile`` overrides the dataset's hardware
    profile (e.g. ``profile.noise_free()`` in tests). Returns ``path``.
    """
    if name not in FAMILIES:
        raise ValueError(f"unknown simulated dataset {name!r}; expected one of {sorted(FAMILIES)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    family = FAMILIES[name]
    s = resolve_scale(scale)
    prof = profile or PROFILES[name]
    plans = trial_plans(family, seed)
    ctx = SimContext(family, prof, seed)
    splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for p in plans:
        splits[p.split].append(p.id)
    from imubench.data.synth.body import SKELETONS

    meta = DatasetMeta(
        name=name,
        version=GENERATOR_VERSION,
        fs=60.0,
        segments=SKELETONS[family].segments,
        splits=splits,
        subject_splits={k: list(v) for k, v in SPLITS_V1[family].items()},
        provenance={
            "generator": "imubench.data.synth",
            "generator_version": GENERATOR_VERSION,
            "seed": seed,
            "scale": s,
            "splits_version": SPLITS_VERSION,
            "profile": prof.to_dict(),
            "source": "simulated",
        },
    )
    it = plans
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(plans, desc=f"generating {name}", unit="trial", disable=not progress)
        it = bar
    path = Path(path)
    with DatasetWriter(path, meta) as writer:
        for plan in it:
            writer.add(simulate_trial(ctx, plan, s))
    if bar is not None:
        bar.close()
    return path


def default_path(name: str, scale: float | str = DEFAULT_SCALE, seed: int = 0) -> Path:
    """Where the catalog keeps a generated dataset: ``<datasets_dir>/<name>-s<scale>-seed<seed>.h5``."""
    from imubench.paths import datasets_dir

    return datasets_dir() / f"{name}-s{resolve_scale(scale):g}-seed{seed}.h5"


__all__ = ["DEFAULT_SCALE", "GENERATOR_VERSION", "SMALL_SCALE", "default_path", "generate_dataset",
           "resolve_scale"]
