"""Dataset releases: the identity a benchmark row belongs to, the same on every machine.

A simulated dataset is generated locally, and numpy's vectorised float64 kernels (sin, cos, exp, ...,
dispatched per CPU feature set) do not round identically on every CPU: the same seed gives data that
differs in the last float32 bit of about 0.3 % of the readings, so the exact content hash differs between
machines. The benchmark's identity is therefore the **release**::

    <name>@<generator version>:scale-<scale>:seed-<seed>:<hardware variant>
    e.g. synth-ergowear@1.5.0:scale-1:seed-0:profile

(an imported real dataset, which no CPU re-computes, is ``<name>@<version>:sha-<content sha256[:12]>``).
Rows are ranked within one release. Each default release has a committed **fingerprint**
(``imubench/data/releases/<release>.json``): per trial its sample count and the float64 mean and standard
deviation of every channel of acc, gyr, mag, quat and pos. A file belongs to its release when its
fingerprint matches within :data:`TOLERANCE` (absolute, in each field's unit: g, rad/s, field norm,
quaternion, m); the observed divergence between CPU feature sets is below 1e-7, a different seed, scale,
hardware or generator differs by more than 1e-3. The exact content hash stays in every record as
provenance; a file whose fingerprint does not match is ranked apart and flagged, never silently ranked
with its release.
"""

from __future__ import annotations

import dataclasses
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imubench.errors import InputError
from imubench.io import atomic_write_json, atomic_write_text

#: Absolute tolerance on every fingerprint number (units of the field: g, rad/s, field norm, quaternion, m).
TOLERANCE = 1e-5
#: Fields whose per-channel mean and std enter a fingerprint.
FIELDS = ("acc", "gyr", "mag", "quat", "pos")
FINGERPRINT_SCHEMA = 1
#: Where the committed fingerprints of the default releases live (package data).
RELEASES_DIR = Path(__file__).with_name("releases")

#: The fresh-subjects section (generalisation): the test subjects of these dataset seeds, scored with every
#: baseline as trained and tuned on seed 0 (no retraining, no tuning). Two test subjects per seed, so five seeds
#: give each dataset 10 people none of the baselines has seen; only their test split is generated.
FRESH_SEEDS: tuple[int, ...] = (1, 2, 3, 4, 5)
FRESH_SECTION = "fresh-subjects"
FIXED_SECTION = "fixed-split"

#: Check outcomes: bit-identical content hash, fingerprint within tolerance, fingerprint off, no reference.
IDENTICAL, MATCH, MISMATCH, UNREFERENCED = "identical", "within-tolerance", "mismatch", "no-reference"


def release_id(name: str, version: str, scale: float | None = None, seed: int | None = None,
               hardware: str | None = None, sha256: str = "") -> str:  # fmt: skip
    """The release a dataset file belongs to (see the module docstring); ``scale`` None means imported."""
    if scale is None:
        return f"{name}@{version}:sha-{sha256[:12]}"
    return f"{name}@{version}:scale-{float(scale):g}:seed-{int(seed or 0)}:{hardware or 'profile'}"


def release_seed(release: str) -> int | None:
    """The dataset seed of a simulated release (``...:seed-3:...`` → 3); None for an imported one."""
    match = re.search(r":seed-(\d+):", release)
    return None if match is None else int(match.group(1))


def release_section(release: str) -> str:
    """:data:`FRESH_SECTION` for a ``profile`` release of one of :data:`FRESH_SEEDS`, else :data:`FIXED_SECTION`."""
    return FRESH_SECTION if release_seed(release) in FRESH_SEEDS and release.endswith(":profile") else FIXED_SECTION


def pooled_release(release: str) -> str:
    """The fresh-subject section's name for the releases it pools: ``...:seed-3:...`` → ``...:seeds-1-5:...``."""
    seeds = f"seeds-{FRESH_SEEDS[0]}-{FRESH_SEEDS[-1]}"
    return re.sub(r":seed-\d+:", f":{seeds}:", release)


def fixed_release(pooled: str) -> str:
    """The seed-0 release beside a pooled one: ``...:seeds-1-5:...`` → ``...:seed-0:...``."""
    return re.sub(r":seeds-\d+-\d+:", ":seed-0:", pooled)


def check_section(section: str) -> str:
    """``section`` when it is :data:`FIXED_SECTION` or :data:`FRESH_SECTION`; otherwise a clear error."""
    if section not in (FIXED_SECTION, FRESH_SECTION):
        raise InputError(f"section must be {FIXED_SECTION!r} or {FRESH_SECTION!r}, got {section!r}")
    return section


def release_folder(release: str) -> str:
    """A file-system-safe folder name for ``release`` (without the dataset name): ``1.5.0_scale-1_seed-0_profile``."""
    tail = release.split("@", 1)[-1]
    return tail.replace(":", "_")


def release_of_record(d: dict[str, Any], seed: Any = None) -> str:
    """The release of a result's ``dataset`` record; records written before releases existed are derived
    from their name, version, scale and seed (hardware ``profile``), so old entries keep their place."""
    if d.get("release"):
        return str(d["release"])
    seed = d.get("seed", seed)
    return release_id(str(d["name"]), str(d["version"]), d.get("scale"), seed, d.get("hardware"), str(d["sha256"]))


# ----------------------------------------------------------------------------------------------------
# Fingerprints
# ----------------------------------------------------------------------------------------------------


def trial_fingerprint(trial: Any) -> dict[str, Any]:
    """``{"n": T, field: [mean per channel..., std per channel...]}`` of one trial (float64 over T and S)."""
    out: dict[str, Any] = {"n": int(trial.n_samples)}
    for name in FIELDS:
        arr = getattr(trial, name, None)
        if arr is None:
            continue
        a = np.asarray(arr, dtype=np.float64).reshape(-1, arr.shape[-1])
        # 9 significant digits: far below the tolerance, and a compact committed file.
        out[name] = [float(f"{x:.9g}") for x in np.concatenate([a.mean(axis=0), a.std(axis=0)])]
    return out


def fingerprint(dataset: Any, trials: dict[str, dict[str, Any]] | None = None,
                progress: bool = False) -> dict[str, Any]:  # fmt: skip
    """The fingerprint of a Dataset (reads every trial unless ``trials`` holds them already)."""
    if trials is None:
        from tqdm.auto import tqdm

        ids = dataset.trial_ids
        trials = {tid: trial_fingerprint(dataset.trial(tid))
                  for tid in tqdm(ids, desc=f"fingerprinting {dataset.name}", unit="trial", disable=not progress,
                                  leave=False)}  # fmt: skip
    fp = {"schema": FINGERPRINT_SCHEMA, "release": dataset.release, "sha256": dataset.sha256,
          "tolerance": TOLERANCE, "trials": dict(sorted(trials.items()))}  # fmt: skip
    partial = getattr(getattr(dataset, "meta", None), "provenance", {}).get("splits_generated")
    if partial:
        fp["splits"] = list(partial)
    return fp


@dataclass
class ReleaseCheck:
    """How a dataset file relates to its release's committed fingerprint."""

    release: str
    status: str  # IDENTICAL, MATCH, MISMATCH or UNREFERENCED
    sha256: str
    reference_sha256: str | None = None
    max_deviation: float | None = None
    worst: str = ""
    problems: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when the file may be ranked with its release (identical or within tolerance)."""
        return self.status in (IDENTICAL, MATCH)

    def record(self) -> dict[str, Any]:
        """The ``release_check`` block of a result's dataset record."""
        return {"status": self.status, "reference_sha256": self.reference_sha256,
                "max_deviation": self.max_deviation, "tolerance": TOLERANCE}  # fmt: skip

    def describe(self) -> str:
        """One line for ``imubench datasets --verify``."""
        if self.status == IDENTICAL:
            return f"{self.release}: identical to the reference (sha256 {self.sha256[:12]})"
        if self.status == MATCH:
            return (
                f"{self.release}: matches the reference fingerprint (max deviation {self.max_deviation:.2g} "
                f"<= {TOLERANCE:g}, at {self.worst}); sha256 {self.sha256[:12]} differs from the reference "
                f"{(self.reference_sha256 or '')[:12]} only in last bits (CPU-dependent rounding)"
            )
        if self.status == MISMATCH:
            return (
                f"{self.release}: DOES NOT MATCH the release fingerprint ({'; '.join(self.problems[:3])}); "
                f"its rows are ranked apart"
            )
        return f"{self.release}: no committed fingerprint for this release (sha256 {self.sha256[:12]})"


def compare(fp: dict[str, Any], ref: dict[str, Any], tolerance: float = TOLERANCE) -> tuple[float, str, list[str]]:
    """Max absolute deviation between fingerprints, where it is, and every structural problem.

    A fingerprint of a partial file or reference (``"splits"``: the splits it holds, e.g. ``["test"]``; a file
    generated with ``--split``) is compared on the trials both hold: a test-only file matches its full release,
    and a full file matches a test-only reference.
    """
    problems = []
    a, b = fp["trials"], ref["trials"]
    if fp.get("splits") or ref.get("splits"):
        both = set(a) & set(b)
        if not both:
            problems.append("no trial in common with the release")
        a, b = {k: a[k] for k in both}, {k: b[k] for k in both}
    missing, extra = sorted(set(b) - set(a)), sorted(set(a) - set(b))
    if missing:
        problems.append(f"{len(missing)} trial(s) of the release missing, e.g. {missing[0]!r}")
    if extra:
        problems.append(f"{len(extra)} trial(s) not in the release, e.g. {extra[0]!r}")
    worst, where = 0.0, ""
    for tid in sorted(set(a) & set(b)):
        x, y = a[tid], b[tid]
        if x.get("n") != y.get("n"):
            problems.append(f"trial {tid!r} has {x.get('n')} samples, the release {y.get('n')}")
            continue
        for name in FIELDS:
            if (name in x) != (name in y) or len(x.get(name, ())) != len(y.get(name, ())):
                problems.append(f"trial {tid!r} field {name!r} differs in shape")
                continue
            if name not in x:
                continue
            dev = float(np.max(np.abs(np.asarray(x[name]) - np.asarray(y[name]))))
            if not dev <= worst:
                worst, where = dev, f"{tid}/{name}"
    if worst > tolerance:
        problems.append(f"max deviation {worst:.3g} at {where} exceeds {tolerance:g}")
    return worst, where, problems


def reference_path(release: str) -> Path:
    """Path of the committed fingerprint of ``release`` (it may not exist)."""
    return RELEASES_DIR / f"{release.replace('@', '_').replace(':', '_')}.json"


def reference_fingerprint(release: str) -> dict[str, Any] | None:
    """The committed fingerprint of ``release``, or None when it has none."""
    path = reference_path(release)
    if not path.exists():
        return None
    return json.loads(path.read_text())  # type: ignore[no-any-return]


def _cache_path(sha256: str) -> Path:
    from imubench.paths import cache_dir

    return cache_dir() / "fingerprints" / f"{sha256}.json"


def cached_fingerprint(dataset: Any, progress: bool = False) -> dict[str, Any]:
    """The dataset's fingerprint, computed once per content hash and kept in the data home's cache."""
    path = _cache_path(dataset.sha256)
    if path.exists():
        try:
            fp = json.loads(path.read_text())
            if fp.get("sha256") == dataset.sha256 and fp.get("schema") == FINGERPRINT_SCHEMA:
                return fp  # type: ignore[no-any-return]
        except (OSError, json.JSONDecodeError):
            pass
    fp = fingerprint(dataset, progress=progress)
    atomic_write_json(path, fp)
    return fp


def store_fingerprint(dataset: Any, trials: dict[str, dict[str, Any]]) -> None:
    """Cache the fingerprint computed while the dataset was written (saves reading it back)."""
    atomic_write_json(_cache_path(dataset.sha256), fingerprint(dataset, trials))


#: check_release's answers in this process, keyed by release, content hash and the committed file's state: every
#: result of a run names its dataset's check, and reading the fingerprints again took 0.6 s per result.
_CHECKED: dict[tuple[str, str, tuple[int, int] | None], ReleaseCheck] = {}


def check_release(dataset: Any, progress: bool = False) -> ReleaseCheck:
    """Check a Dataset against its release's committed fingerprint (exact hash first, then tolerance)."""
    rel = dataset.release
    path = reference_path(rel)
    stat = path.stat() if path.exists() else None
    key = (rel, dataset.sha256, None if stat is None else (stat.st_mtime_ns, stat.st_size))
    if key not in _CHECKED:
        _CHECKED[key] = _check_release(dataset, progress)
    return dataclasses.replace(_CHECKED[key])


def _check_release(dataset: Any, progress: bool) -> ReleaseCheck:
    rel = dataset.release
    ref = reference_fingerprint(rel)
    if ref is None:
        return ReleaseCheck(rel, UNREFERENCED, dataset.sha256)
    if ref.get("sha256") == dataset.sha256 or dataset.sha256 in ref.get("known_sha256", {}):
        return ReleaseCheck(rel, IDENTICAL, dataset.sha256, ref.get("sha256"), 0.0)
    worst, where, problems = compare(cached_fingerprint(dataset, progress), ref)
    status = MISMATCH if problems else MATCH
    return ReleaseCheck(rel, status, dataset.sha256, ref.get("sha256"), worst, where, tuple(problems))


def verify_dataset(dataset: Any, progress: bool = False) -> ReleaseCheck:
    """Read every trial once: recompute the content hash (integrity) and the fingerprint, and check both.

    A file whose recorded content hash does not match its data is a MISMATCH (corrupt or edited), whatever
    its fingerprint; otherwise the result is :func:`check_release` with a freshly computed fingerprint.
    """
    from tqdm.auto import tqdm

    from imubench.data.format import content_hash, read_trial, trial_hash

    hashes, trials = {}, {}
    for tid in tqdm(dataset.trial_ids, desc=f"verifying {dataset.name}", unit="trial", disable=not progress,
                    leave=False):  # fmt: skip
        # Read without the per-trial hash check: this function hashes the data itself and reports a mismatch.
        trial = read_trial(dataset.path, tid, dataset.segments, verify_hash=False)
        hashes[tid] = trial_hash(trial)
        trials[tid] = trial_fingerprint(trial)
    digest = content_hash(dataset.meta, hashes)
    if digest != dataset.sha256:
        return ReleaseCheck(
            dataset.release,
            MISMATCH,
            dataset.sha256,
            problems=(
                f"content hash mismatch: the file records {dataset.sha256[:12]}, its data hashes to {digest[:12]}",
            ),
        )
    store_fingerprint(dataset, trials)
    return check_release(dataset)


def write_reference(dataset: Any, progress: bool = True, known: dict[str, str] | None = None) -> Path:
    """Maintainer: commit the fingerprint of ``dataset`` as its release's reference (``imubench datasets
    --write-fingerprints``). ``known`` adds other content hashes of the same release (sha256 -> where it was
    computed). A file that matches the committed fingerprint within tolerance but not bit for bit (another CPU)
    keeps the committed numbers and is added to ``known_sha256``, so a regeneration does not churn the file."""
    fp = cached_fingerprint(dataset, progress)
    old = reference_fingerprint(dataset.release) or {}
    if old and old.get("sha256") != fp["sha256"] and not compare(fp, old)[2]:
        # The same release computed on another CPU (last-bit rounding): keep the committed fingerprint and
        # record this content hash as a known one, instead of rewriting every number.
        from imubench.sysinfo import environment

        known = {**(known or {}), fp["sha256"]: str(environment().get("cpu") or "another machine")}
        fp = dict(old)
    fp = {**fp, "known_sha256": {**old.get("known_sha256", {}), **(known or {})}}
    path = reference_path(dataset.release)
    # One trial per line: compact, and a regenerated release shows up as a readable diff.
    head = {k: v for k, v in fp.items() if k != "trials"}
    lines = [json.dumps(head, sort_keys=True)[:-1] + ', "trials": {']
    items = list(fp["trials"].items())
    lines += [
        f"  {json.dumps(t)}: {json.dumps(v, sort_keys=True)}{',' if i < len(items) - 1 else ''}"
        for i, (t, v) in enumerate(items)
    ]
    atomic_write_text(path, "\n".join(lines) + "\n}}\n")
    return path
