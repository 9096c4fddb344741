"""Compare two estimators on one dataset split: per-segment and overall QAD difference with a paired
bootstrap 95 % confidence interval (seeded, so the interval is reproducible).

The difference is ``A − B`` in degrees (negative: A has the lower error). By default the bootstrap resamples
**subjects** with replacement and, within each drawn subject, its trials (:mod:`imubench.results.uncertainty`):
errors are tied to the person, so trials of one subject are not independent draws. ``resampling="trial"``
resamples trials as if they were, and is labelled so. Each trial's mean QAD is weighted by its number of valid
samples, so the point estimate equals the difference of the pooled means (the paper's figure). A gain is "real"
at the 95 % level when the interval excludes zero; with fewer than 5 subjects the interval is marked "few
subjects", and with one subject there is none.

A name may have results with several parameter sets (``imubench evaluate madgwick-marg -p beta=0.3``): the
comparison then uses the registered defaults unless told otherwise (``params_a``/``params_b``; on the command
line ``--a-param``/``--b-param name=value``), says so in ``notes``, and names every side's parameters in the
header. A name may also be a ``module:Class`` or ``path/to/file.py:Class`` spec (its results' name is used).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench.data.release import FIXED_SECTION, FRESH_SECTION, check_section, release_of_record, release_section
from imubench.errors import InputError, UnknownNameError, did_you_mean
from imubench.leaderboard.fresh import fresh_pair
from imubench.leaderboard.rows import boards_of
from imubench.leaderboard.store import release_key
from imubench.results import Result, jsonable, validate_result
from imubench.results.uncertainty import (
    N_BOOT,
    NEEDS_TWO_NOTE,
    Resampling,
    check_options,
    interval_note,
    replicate_counts,
    replicate_means,
    resample,
)


@dataclass
class Comparison:
    """Rows ``{segment, a_mean_deg, b_mean_deg, diff_deg, ci_low_deg, ci_high_deg, p_value, verdict}``.

    The first row is ``overall``; the rest are per segment, in dataset order. ``ci_*`` and ``p_value`` are None
    where no interval exists (subject resampling over one subject: ``note``).
    """

    a: str
    b: str
    dataset: dict[str, Any]
    split: dict[str, Any]
    n_trials: int
    n_boot: int
    seed: int
    rows: list[dict[str, Any]] = field(default_factory=list)
    resampling: str = "subject"
    n_subjects: int = 0
    note: str = ""
    a_params: dict[str, Any] = field(default_factory=dict)
    b_params: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # how each side's parameter set was chosen, where it mattered
    #: The movement types compared when not all of them: e.g. ``"random only"``, ``"all but random"`` ("": all).
    movements: str = ""
    #: Where each side's scores come from: ``"reference board"``, ``"local board"`` or ``"result file"``.
    a_origin: str = ""
    b_origin: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The record, with the overall figures on top: ``difference_deg``, ``ci95``, ``resampling``,
        ``n_subjects``, ``note``."""
        overall = self.rows[0] if self.rows else {}
        low = overall.get("ci_low_deg")
        head = {"difference_deg": overall.get("diff_deg"),
                "ci95": None if low is None else [low, overall["ci_high_deg"]]}  # fmt: skip
        return jsonable(head | asdict(self))

    as_dict = to_dict  # deprecated name (one verb for records: to_dict)


def split_name(name: str) -> tuple[str, str]:
    """``name`` or ``name@version`` -> (estimator name, version or ""); a ``module:Class`` /
    ``path/to/file.py:Class`` spec becomes the name its results carry (its code is loaded now)."""
    from imubench.estimators import estimator_info
    from imubench.estimators.sources import is_spec

    est, at, version = name.rpartition("@")
    if not at or "/" in version or ":" in version:
        est, version = name, ""
    if is_spec(est):
        est = estimator_info(est).name
    return est, version


def _candidates(name: str, dataset: str | None, directory: Any) -> list[dict[str, Any]]:
    from imubench import leaderboard
    from imubench.paths import results_dir

    est, version = split_name(name)
    # Both boards, as the printed board reads them: the committed reference rows answer a new data home too.
    found = [d for path, board in boards_of(directory)
             for d in leaderboard.load_entries(path, [dataset] if dataset else None, board=board)
             if d["estimator"]["name"] == est]  # fmt: skip
    folders = [results_dir() / dataset] if dataset else [p for p in results_dir().iterdir() if p.is_dir()]
    for folder in folders:
        for path in sorted(folder.glob(f"{est}__*.json")) if folder.is_dir() else []:
            try:
                d = json.loads(path.read_text())
                validate_result(d, str(path))
            except Exception:  # noqa: BLE001 - a stray file is not a candidate
                continue
            if d["estimator"]["name"] == est:
                found.append(d)
    # The fresh-subject seeds' entries and results are compared pooled (section="fresh-subjects"), never one seed
    # by name.
    found = [d for d in found if release_section(release_of_record(d["dataset"])) == FIXED_SECTION]
    return [d for d in found if not version or str(d["estimator"]["version"]) == version]


def _load(x: Any) -> dict[str, Any] | None:
    if isinstance(x, Result):
        return x.to_dict()
    if isinstance(x, dict):
        validate_result(x)
        return x
    p = Path(x)
    if p.suffix == ".json" and p.exists():
        return Result.load(p).to_dict()
    return None


def _params_key(params: Any) -> str:
    return json.dumps(jsonable(params or {}), sort_keys=True)


def params_text(params: dict[str, Any]) -> str:
    """``beta=0.041, broad_compat=False`` (sorted; ``no parameters`` when empty)."""
    return ", ".join(f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in sorted(params.items())) or \
        "no parameters"  # fmt: skip


def registered_defaults(name: str) -> dict[str, Any] | None:
    """The parameters a registered ``name`` runs with by default (as results record them), or None when ``name``
    is not registered (e.g. a submission) or cannot be built here."""
    from imubench.errors import ImubenchError
    from imubench.estimators.recipe import resolve_estimator

    try:
        return resolve_estimator(name).params
    except (ImubenchError, ImportError):
        return None


def choose_params(cands: list[dict[str, Any]], name: str, wanted: dict[str, Any] | None,
                  side: str) -> tuple[list[dict[str, Any]], str]:  # fmt: skip
    """The candidates of one parameter set and a note saying how it was chosen ("" when there was no choice).

    ``wanted`` (text or values, read by the registered constructor's types) picks the set that has them, on top of
    the registered defaults; without it, one set is used as it is and several mean the registered defaults.
    """
    from imubench.estimators.registry import typed_params

    groups: dict[str, list[dict[str, Any]]] = {}
    for d in cands:
        groups.setdefault(_params_key(d["estimator"].get("params")), []).append(d)
    listed = "; ".join(f"({params_text(json.loads(k))})" for k in sorted(groups))
    est = cands[0]["estimator"]["name"]
    option = f"--{side.lower()}-param NAME=VALUE"
    if wanted:
        try:
            typed, defaults = typed_params(est, dict(wanted)), registered_defaults(est) or {}
        except KeyError:  # not registered (a submission): the recorded values, compared as text too
            typed, defaults = dict(wanted), {}
        target = jsonable({**defaults, **typed})

        def matches(p: dict[str, Any]) -> bool:
            return all(k in p and (p[k] == v or str(p[k]) == str(v)) for k, v in target.items())

        hits = [k for k in groups if matches(json.loads(k))]
        if len(hits) != 1:
            what = "no result" if not hits else f"{len(hits)} results"
            raise InputError(f"{what} of {name!r} with {params_text(dict(wanted))} on this dataset release; its "
                             f"parameter sets: {listed}")  # fmt: skip
        return groups[hits[0]], f"{side} = {est}: the parameter set asked for ({params_text(dict(wanted))})"
    if len(groups) == 1:
        return cands, ""
    defaults = registered_defaults(est)
    key = None if defaults is None else _params_key(defaults)
    if key not in groups:
        raise InputError(f"{name!r} has {len(groups)} parameter sets on this dataset release and none is the "
                         f"registered default: {listed}; choose one with {option}")  # fmt: skip
    return groups[key], (f"{side} = {est}: {len(groups)} parameter sets found; using the registered defaults "
                         f"(others: {'; '.join(f'({params_text(json.loads(k))})' for k in sorted(groups) if k != key)}"
                         f"); choose another with {option}")  # fmt: skip


def resolve_pair(a: Any, b: Any, dataset: str | None = None, directory: str | os.PathLike[str] | None = None,
                 params_a: dict[str, Any] | None = None, params_b: dict[str, Any] | None = None,
                 notes: list[str] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:  # fmt: skip
    """Result dicts for ``a`` and ``b``: Results, result/entry JSON paths, or names (``name``, ``name@version`` or a
    ``module:Class`` / ``file.py:Class`` spec) looked up in the reference and local boards (``directory``: the local
    one) and in ``results_dir()``; the pair must share one dataset release and split (a board entry is preferred to
    a loose result file, then the latest).

    Of a name with several parameter sets the registered defaults are used, or the set ``params_a``/``params_b``
    names (:func:`choose_params`); how each was chosen is appended to ``notes``.
    """
    da, db = _load(a), _load(b)
    ca = [da] if da is not None else _candidates(str(a), dataset, directory)
    cb = [db] if db is not None else _candidates(str(b), dataset, directory)
    for x, c in ((a, ca), (b, cb)):
        if not c:
            where = f" on {dataset}" if dataset else ""
            raise UnknownNameError(f"no result or leaderboard entry for {x!r}{where}; run `imubench evaluate {x} "
                              f"--dataset ...` first or pass a result JSON file")  # fmt: skip

    def key(d: dict[str, Any]) -> tuple[str, str]:
        # By release, as the board ranks: the same release computed on another CPU differs in last bits only.
        return release_key(d["dataset"])[0], d["split"]["trials_sha256"]

    common = sorted({key(d) for d in ca} & {key(d) for d in cb})
    if not common:
        raise InputError(
            f"{a!r} and {b!r} were not evaluated on the same dataset content and split: "
            f"{sorted({k[0] for k in map(key, ca)})} vs {sorted({k[0] for k in map(key, cb)})}"
        )
    if len(common) > 1:
        raise InputError(f"{a!r} and {b!r} share several dataset releases or splits ({[c[0] for c in common]}); "
                         "pass result JSON files to choose one")  # fmt: skip

    def latest(x: Any, c: list[dict[str, Any]], given: bool, wanted: dict[str, Any] | None,
               side: str) -> dict[str, Any]:  # fmt: skip
        c = [d for d in c if key(d) == common[0]]
        if not given:  # a name: of several parameter sets, the defaults or the one asked for
            c, note = choose_params(c, str(x), wanted, side)
            if note and notes is not None:
                notes.append(note)
        elif wanted:
            raise InputError(f"parameters for {side} ({params_text(dict(wanted))}) choose among a name's results; "
                             f"{x!r} is one result already")  # fmt: skip
        # A board entry (reference or local) before a loose result file, then the latest.
        return max(c, key=lambda d: ("entry" in d, d.get("date", "")))

    return latest(a, ca, da is not None, params_a, "A"), latest(b, cb, db is not None, params_b, "B")


def _matrix(d: dict[str, Any], trials: list[str]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    by = {r["trial"]: r for r in d["per_trial"]}
    mean = np.array([[np.nan if v is None else v for v in by[t]["per_segment_qad_mean_deg"]] for t in trials])
    n = np.array([by[t]["per_segment_n"] for t in trials], dtype=np.float64)
    return mean, n


def _subjects(d: dict[str, Any], trials: list[str]) -> list[str]:
    by = {r["trial"]: r for r in d["per_trial"]}
    missing = [t for t in trials if not by[t].get("subject")]
    if missing:
        raise InputError(f"result of {d['estimator']['name']!r} names no subject for trial {missing[0]!r} "
                         "(an old result?); compare with resampling='trial' (--resampling trial)")  # fmt: skip
    return [str(by[t]["subject"]) for t in trials]


def only_movements(result: dict[str, Any], keep: Sequence[str] = (), skip: Sequence[str] = ()) -> dict[str, Any]:
    """``result`` with the trials of the movement types in ``keep`` (all when empty) less those in ``skip``; an
    InputError names a type the result has no trial of, and the types it has."""
    kinds = sorted({str(t.get("sequence")) for t in result["per_trial"] if t.get("sequence")})
    for kind in (*keep, *skip):
        if kind not in kinds:
            raise InputError(f"no {kind!r} trials in the result of {result['estimator']['name']!r}; its movement "
                             f"types: {', '.join(kinds) or 'none recorded'}.{did_you_mean(kind, kinds)}")  # fmt: skip
    trials = [
        t for t in result["per_trial"] if (not keep or t.get("sequence") in keep) and t.get("sequence") not in skip
    ]
    if not trials:
        raise InputError(f"no trial is left of {result['estimator']['name']!r} with movement types {list(keep)} "
                         f"less {list(skip)}")  # fmt: skip
    return {**result, "per_trial": trials}


def movements_text(keep: Sequence[str] = (), skip: Sequence[str] = ()) -> str:
    """How a comparison's movement filter reads: ``"random only"``, ``"all but random"``, ``""`` for all."""
    text = " + ".join(keep) + " only" if keep else "all"
    return "" if not keep and not skip else text + (f" but {' + '.join(skip)}" if skip else "")


def compare(a: Any, b: Any, dataset: str | None = None, n_boot: int = N_BOOT, seed: int = 0,
            directory: str | os.PathLike[str] | None = None, resampling: Resampling = "subject",
            section: str = FIXED_SECTION, params_a: dict[str, Any] | None = None,
            params_b: dict[str, Any] | None = None, movements: Sequence[str] = (),
            skip_movements: Sequence[str] = ()) -> Comparison:  # fmt: skip
    """Paired bootstrap comparison of ``a`` and ``b`` (see :func:`resolve_pair` for what they may be, and how
    ``params_a``/``params_b`` choose among a name's parameter sets).

    Degrees; ``diff = A − B``; 95 % percentile interval from ``n_boot`` replicates (seeded) that resample
    subjects and their trials (``resampling="subject"``, the default) or trials alone (``"trial"``).
    ``section="fresh-subjects"`` compares the two estimators' board entries on the fresh-subject seeds, pooled
    (:mod:`imubench.leaderboard.fresh`; ``a`` and ``b`` are names, ``dataset`` is required). ``movements`` keeps
    only the trials of those movement types (sequences: ``random``, ``circuit``, ...), ``skip_movements`` leaves
    those out (:func:`only_movements`).
    """
    check_options(resampling, n_boot)
    notes: list[str] = []
    if check_section(section) == FRESH_SECTION:
        if params_a or params_b:
            raise InputError(f"the {FRESH_SECTION} section compares the board's baseline rows; drop "
                             "--a-param/--b-param")  # fmt: skip
        if not dataset:
            raise InputError(f"comparing on the {FRESH_SECTION} section needs the dataset (--dataset NAME)")
        ra, rb = fresh_pair(str(a), str(b), dataset, directory)
    else:
        ra, rb = resolve_pair(a, b, dataset, directory, params_a, params_b, notes)
    keep, skip = tuple(movements or ()), tuple(skip_movements or ())
    if keep or skip:
        ra, rb = only_movements(ra, keep, skip), only_movements(rb, keep, skip)
    ta = sorted(r["trial"] for r in ra["per_trial"])
    tb = sorted(r["trial"] for r in rb["per_trial"])
    if ta != tb:
        raise InputError(f"{a!r} and {b!r} cover different trials ({len(ta)} vs {len(tb)})")
    ma, na = _matrix(ra, ta)
    mb, nb = _matrix(rb, ta)
    if not np.array_equal(na, nb):
        raise InputError("valid-sample counts differ between the two results; they were not scored on the same data")
    # Trial resampling treats every trial as its own cluster; the count of real subjects is still reported.
    subjects = _subjects(ra, ta) if resampling == "subject" else list(ta)
    n_subjects = len({str(r.get("subject")) for r in ra["per_trial"]})
    note = interval_note(resampling, n_subjects)
    drawn = None if note == NEEDS_TWO_NOTE else resample(subjects, n_boot, seed, resampling)
    counts = None if drawn is None else replicate_counts(*drawn, len(ta))
    segments = [r["segment"] for r in ra["per_segment"]]
    rows = []
    # overall: per-trial pooled means over segments, weighted by valid samples
    wa = na.sum(axis=1)
    oa = np.nansum(ma * na, axis=1) / np.maximum(wa, 1e-300)
    ob = np.nansum(mb * na, axis=1) / np.maximum(wa, 1e-300)
    columns = [("overall", oa, ob, wa)] + [(s, ma[:, i], mb[:, i], na[:, i]) for i, s in enumerate(segments)]
    for name, xa, xb, w in columns:
        w = np.where(np.isfinite(xa) & np.isfinite(xb), w, 0.0)
        tot = w.sum()
        mean_a = float(np.nansum(xa * w) / tot) if tot else float("nan")
        mean_b = float(np.nansum(xb * w) / tot) if tot else float("nan")
        row = {"segment": name, "a_mean_deg": mean_a, "b_mean_deg": mean_b, "diff_deg": mean_a - mean_b,
               "ci_low_deg": None, "ci_high_deg": None, "p_value": None, "verdict": NEEDS_TWO_NOTE}  # fmt: skip
        if counts is not None:
            boots = replicate_means(xa, w, counts) - replicate_means(xb, w, counts)
            lo, hi = np.percentile(boots, [2.5, 97.5])
            verdict = "A better" if hi < 0 else "B better" if lo > 0 else "no significant difference"
            row.update(ci_low_deg=float(lo), ci_high_deg=float(hi), verdict=verdict,
                       p_value=float(min(1.0, 2 * min((boots <= 0).mean(), (boots >= 0).mean()))))  # fmt: skip
        rows.append(row)
    name_a = f"{ra['estimator']['name']}@{ra['estimator']['version']}"
    name_b = f"{rb['estimator']['name']}@{rb['estimator']['version']}"
    return Comparison(name_a, name_b, ra["dataset"], ra["split"], len(ta), n_boot, seed, rows, resampling,
                      n_subjects, note, dict(ra["estimator"].get("params") or {}),
                      dict(rb["estimator"].get("params") or {}), notes, movements_text(keep, skip),
                      _origin(ra), _origin(rb))  # fmt: skip


def _origin(d: dict[str, Any]) -> str:
    board = (d.get("entry") or {}).get("board")
    return f"{board} board" if board else "result file"


def p_cell(p: float | None, n_boot: int) -> str:
    """A bootstrap p-value as printed: never ``0.0000`` (no replicate crossed zero reads ``< 1/n_boot``)."""
    if p is None:
        return "-"
    return f"< {1 / n_boot:.2g}" if p == 0 else f"{p:.4f}"


def format_comparison(c: Comparison) -> str:
    """The printed comparison table."""
    from tabulate import tabulate

    what = (f"paired bootstrap over subjects ({c.n_subjects} subjects, each drawn with its own trials resampled)"
            if c.resampling == "subject" else
            "paired bootstrap over trials (trials treated as independent, subjects ignored)")  # fmt: skip
    where = (f"release {c.dataset['release']} (the {FRESH_SECTION} section: test subjects of seeds "
             f"{', '.join(map(str, c.dataset['seeds']))}, pooled)" if c.dataset.get("seeds") else
             f"release {c.dataset['release']} (A's file sha256 {c.dataset['sha256'][:12]})" if c.dataset.get("release")
             else f"(sha256 {c.dataset['sha256'][:12]})")  # fmt: skip
    movement = f" (movement: {c.movements})" if c.movements else ""

    def side(name: str, params: dict[str, Any], origin: str) -> str:
        source = " from a result file" if origin == "result file" else f" from the {origin}" if origin else ""
        return f"{name} ({params_text(params)}){source}"

    head = (f"A = {side(c.a, c.a_params, c.a_origin)}, B = {side(c.b, c.b_params, c.b_origin)} on "
            f"{c.dataset['name']} {where} split "
            f"{c.split['name']}: {c.n_trials} trials{movement}; {what}, {c.n_boot} resamples, seed {c.seed}"
            f"{' [' + c.note + ']' if c.note else ''}; diff = A - B in degrees, negative means A is better"
            )  # fmt: skip
    head += "".join(f"\nnote: {n}" for n in c.notes)

    def ci(r: dict[str, Any]) -> str:
        return "-" if r["ci_low_deg"] is None else f"[{r['ci_low_deg']:+.2f}, {r['ci_high_deg']:+.2f}]"

    rows = [[r["segment"], f"{r['a_mean_deg']:.2f}", f"{r['b_mean_deg']:.2f}", f"{r['diff_deg']:+.2f}", ci(r),
             p_cell(r["p_value"], c.n_boot), r["verdict"]] for r in c.rows]  # fmt: skip
    return head + "\n\n" + tabulate(rows, headers=["segment", "A", "B", "diff", "95% CI", "p", "verdict"],
                                    tablefmt="github", disable_numparse=True)  # fmt: skip
