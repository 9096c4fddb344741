"""check_estimator: the conformance suite any estimator (built-in or third-party) can run.

It feeds an estimator short recordings through the contract of :mod:`imubench.estimators` and checks
output shape and unit norm, that ``estimate`` (when present) equals stepping, causality (changing the
inputs after sample t changes no output at or before t), that ``reset`` makes a second run identical
(also after another trial), and that no reference data is reachable from what the estimator is given or
keeps. Every check runs; all failures are reported together.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imubench.errors import ImubenchError, InputError, UnknownNameError
from imubench.estimators import TrialSpec, causality, make_estimator
from imubench.rotations import difference_up_to_sign
from imubench.scoring import first_bad_sample

#: The only fields an estimator may be told before a trial.
ALLOWED_SPEC_FIELDS = frozenset({"segments", "fs", "dataset", "use_magnetometer"})
#: Tolerance on ``| |q| - 1 |`` of estimator outputs.
NORM_TOL = 1e-5
BUILTIN_NAME = "imubench-check"
#: Samples of the built-in recording (20 s at 60 Hz): long enough that a look-ahead starting late is reached.
BUILTIN_SAMPLES = 1200
#: Items looked at per container when searching an estimator's state (keeps big buffers cheap to scan).
_MAX_ITEMS = 1000


@dataclass
class CheckResult:
    """One named check: passed, failed (with what went wrong) or skipped (with why)."""

    name: str
    passed: bool
    detail: str = ""
    skipped: bool = False


@dataclass
class CheckReport:
    """Outcome of :func:`check_estimator`: one :class:`CheckResult` per check, in order."""

    estimator: str
    recordings: list[str]
    results: list[CheckResult] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.passed or r.skipped for r in self.results)

    @property
    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if not (r.passed or r.skipped)]

    def __getitem__(self, name: str) -> CheckResult:
        for r in self.results:
            if r.name == name:
                return r
        raise UnknownNameError(f"no check named {name!r}; checks: {[r.name for r in self.results]}")

    def to_dict(self) -> dict[str, Any]:
        return {"estimator": self.estimator, "recordings": self.recordings, "passed": self.passed,
                "checks": [dataclasses.asdict(r) for r in self.results]}  # fmt: skip

    as_dict = to_dict  # deprecated name (one verb for records: to_dict)

    def __str__(self) -> str:
        lines = [f"check_estimator({self.estimator}) on {', '.join(self.recordings)}:"]
        for r in self.results:
            mark = "skip" if r.skipped else ("ok  " if r.passed else "FAIL")
            lines.append(f"  [{mark}] {r.name}" + (f": {r.detail}" if r.detail else ""))
        return "\n".join(lines)


class EstimatorCheckError(ImubenchError, AssertionError):
    """An estimator failed one or more conformance checks; ``.report`` holds every result."""

    def __init__(self, report: CheckReport):
        self.report = report
        failed = "\n".join(f"  - {r.name}: {r.detail}" for r in report.failures)
        super().__init__(f"estimator {report.estimator} failed {len(report.failures)} check(s):\n{failed}")


@dataclass
class Recording:
    """One recording the checks run on: a trial's readings (``(T, S, 3)`` float32), ``dt`` and its spec."""

    name: str
    spec: TrialSpec
    acc: NDArray[np.float32]
    gyr: NDArray[np.float32]
    mag: NDArray[np.float32]
    dt: NDArray[np.float64]
    quat: NDArray[Any]  # kept by the checker only, to prove the estimator cannot reach it

    @property
    def n_samples(self) -> int:
        return int(self.acc.shape[0])


class CheckFailed(Exception):
    """Raised by a check function: the estimator failed it (the message is the check's detail)."""


def check_estimator(
    estimator: Any,
    dataset: Any = None,
    *,
    split: str | None = None,
    trials: int = 1,
    max_samples: int | None = None,
    atol: float = 1e-6,
    raise_on_failure: bool = True,
    skip: Sequence[str] = (),
) -> CheckReport:
    """Run the conformance suite on ``estimator`` (an instance or a registered name).

    ``dataset``: None for a built-in in-memory recording (3 segments, 60 Hz, ``max_samples`` or
    :data:`BUILTIN_SAMPLES` samples; no files), a :class:`~imubench.data.Dataset`, a catalog name, a canonical
    file path or a :class:`~imubench.data.Trial`. ``split`` (default ``"test"`` or the first split) and
    ``trials`` (count) pick the trials; each is used whole unless ``max_samples`` cuts it, so causality is
    checked over whole trials. ``skip`` names checks (:data:`CHECK_NAMES`) not to run; each check is also a
    module-level function (``check_causality_prefix(ctx)``) that :func:`run_check` runs alone. Outputs are compared up
    to the quaternion sign with tolerance ``atol`` (radian-scale, on components). Inputs are
    ``(T, S, 3)`` float32 (acc g, gyr rad/s, mag normalised) and ``dt`` s; outputs ``(T, S, 4)``
    ``(w, x, y, z)`` segment->NWU world. Raises :class:`EstimatorCheckError` listing every failed check
    unless ``raise_on_failure=False``; returns the :class:`CheckReport`.
    """
    if max_samples is not None and max_samples < 4:
        raise InputError(f"max_samples must be at least 4 to test causality, got {max_samples}")
    if trials < 1:
        raise InputError(f"trials must be >= 1, got {trials}")
    est = make_estimator(estimator) if isinstance(estimator, str) else estimator
    label = estimator if isinstance(estimator, str) else getattr(est, "registry_name", type(est).__name__)
    ctx = check_context(est, dataset, split=split, trials=trials, max_samples=max_samples, atol=atol)
    report = CheckReport(estimator=str(label), recordings=[r.name for r in ctx.recs])
    unknown = [n for n in skip if n not in CHECK_NAMES]
    if unknown:
        raise UnknownNameError.of("check", unknown[0], CHECK_NAMES)
    _run_checks(ctx, report, tuple(skip))
    if raise_on_failure and not report.passed:
        raise EstimatorCheckError(report)
    return report


# ----------------------------------------------------------------------------------------------------
# Recordings
# ----------------------------------------------------------------------------------------------------


def recordings(
    dataset: Any = None, split: str | None = None, trials: int = 1, max_samples: int | None = None
) -> Iterator[Recording]:
    """The recordings :func:`check_estimator` runs on (its ``dataset``, ``split``, ``trials``, ``max_samples``)."""
    from imubench.data import Dataset, Trial

    if dataset is None:
        from imubench.data.toy import toy_trial

        n = BUILTIN_SAMPLES if max_samples is None else max_samples
        yield _from_trial(toy_trial(n_samples=n, seed=0), BUILTIN_NAME, n)
        return
    if isinstance(dataset, Trial):
        yield _from_trial(dataset, "trial", max_samples)
        return
    if not isinstance(dataset, Dataset):
        from imubench.data.catalog import open_dataset

        dataset = open_dataset(dataset)
    if split is None:
        split = "test" if "test" in dataset.splits else sorted(dataset.splits)[0]
    for tid in dataset.split(split)[:trials]:
        yield _from_trial(dataset.trial(tid), dataset.name, max_samples)


def _from_trial(trial: Any, dataset_name: str, max_samples: int | None) -> Recording:
    n = trial.n_samples if max_samples is None else min(trial.n_samples, max_samples)
    if n < 4:
        raise InputError(f"trial {trial.id!r} has {trial.n_samples} samples; check_estimator needs at least 4")
    spec = TrialSpec(segments=tuple(trial.segments), fs=float(trial.fs), dataset=dataset_name)
    return Recording(
        name=f"{dataset_name}:{trial.id}[:{n}]", spec=spec,
        acc=np.array(trial.acc[:n], dtype=np.float32), gyr=np.array(trial.gyr[:n], dtype=np.float32),
        mag=np.array(trial.mag[:n], dtype=np.float32), dt=np.array(trial.dt()[:n], dtype=np.float64),
        quat=trial.quat,
    )  # fmt: skip


def _prefix(rec: Recording, k: int) -> Recording:
    """The first ``k`` samples of ``rec``."""
    return dataclasses.replace(
        rec, acc=rec.acc[:k].copy(), gyr=rec.gyr[:k].copy(), mag=rec.mag[:k].copy(), dt=rec.dt[:k].copy()
    )


def _perturb_after(rec: Recording, t: int, seed: int) -> Recording:
    """A copy whose inputs after sample ``t`` are replaced by different, still plausible readings."""
    rng = np.random.default_rng(seed)
    out = dataclasses.replace(rec, acc=rec.acc.copy(), gyr=rec.gyr.copy(), mag=rec.mag.copy(), dt=rec.dt.copy())
    tail = slice(t + 1, None)
    out.acc[tail] = -rec.acc[tail][::-1] + rng.normal(scale=0.2, size=out.acc[tail].shape)
    out.gyr[tail] = rec.gyr[tail][::-1] * 1.5 + 0.3
    out.mag[tail] = rec.mag[tail][:, :, [1, 2, 0]]
    out.dt[tail] = rec.dt[tail] * 1.25
    return out


# ----------------------------------------------------------------------------------------------------
# Running an estimator
# ----------------------------------------------------------------------------------------------------


def _stream(est: Any, rec: Recording) -> NDArray[np.float64]:
    """Reset, then step through ``rec`` with fresh copies of each sample; ``(T, S, 4)``."""
    s = rec.spec.n_segments
    est.reset(rec.spec)
    out = np.empty((rec.n_samples, s, 4))
    for k in range(rec.n_samples):
        q = np.asarray(est.step(rec.acc[k].copy(), rec.gyr[k].copy(), rec.mag[k].copy(), float(rec.dt[k])))
        if q.shape != (s, 4):
            raise CheckFailed(f"step() returned shape {q.shape} at sample {k}, expected ({s}, 4)")
        out[k] = q
    return out


def _batch(est: Any, rec: Recording, dt: Any = None) -> NDArray[np.float64]:
    """Reset, then ``estimate`` the whole recording; ``(T, S, 4)``."""
    expected = (rec.n_samples, rec.spec.n_segments, 4)
    est.reset(rec.spec)
    q = np.asarray(est.estimate(rec.acc.copy(), rec.gyr.copy(), rec.mag.copy(), rec.dt.copy() if dt is None else dt))
    if q.shape != expected:
        raise CheckFailed(f"estimate() returned shape {q.shape}, expected {expected}")
    return q.astype(np.float64)


def _validate_output(q: NDArray[np.float64], what: str) -> None:
    finite = np.all(np.isfinite(q), axis=-1)
    if not finite.all():
        raise CheckFailed(f"{what} output is not finite at {first_bad_sample(~finite)}")
    off = np.abs(np.linalg.norm(q, axis=-1) - 1.0) > NORM_TOL
    if off.any():
        k, s = np.argwhere(off)[0][:2]
        raise CheckFailed(f"{what} output is not unit norm at sample {k}, segment {s} "
                      f"(|q| = {np.linalg.norm(q[k, s]):.6g}; tolerance {NORM_TOL})")  # fmt: skip


# ----------------------------------------------------------------------------------------------------
# The checks: module-level functions, each ``check_x(ctx) -> detail``, raising CheckFailed on failure
# ----------------------------------------------------------------------------------------------------


@dataclass
class CheckContext:
    """What the checks share: the estimator, the recordings, the tolerance and the outputs computed so far
    (``streamed``/``batched`` by recording name, filled by :func:`check_step_output` and
    :func:`check_estimate_output`; a check that needs them computes them when they are missing)."""

    est: Any
    recs: list[Recording]
    atol: float = 1e-6
    streamed: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    batched: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def has_estimate(self) -> bool:
        return callable(getattr(self.est, "estimate", None))

    def stream(self, rec: Recording) -> NDArray[np.float64]:
        if rec.name not in self.streamed:
            self.streamed[rec.name] = _stream(self.est, rec)
        return self.streamed[rec.name]

    def batch(self, rec: Recording) -> NDArray[np.float64]:
        if rec.name not in self.batched:
            self.batched[rec.name] = _batch(self.est, rec)
        return self.batched[rec.name]


def check_context(
    estimator: Any,
    dataset: Any = None,
    *,
    split: str | None = None,
    trials: int = 1,
    max_samples: int | None = None,
    atol: float = 1e-6,
) -> CheckContext:
    """The :class:`CheckContext` of ``estimator`` (an instance or a registered name) on the recordings
    :func:`check_estimator` would use, so that :func:`run_check` runs one check alone:
    ``run_check("causality_prefix", check_context(est, max_samples=200))``."""
    est = make_estimator(estimator) if isinstance(estimator, str) else estimator
    return CheckContext(est, list(recordings(dataset, split, trials, max_samples)), atol)


def check_interface(ctx: CheckContext) -> str:
    """The estimator has ``reset(spec)`` and ``step(acc, gyr, mag, dt)`` (``estimate`` is optional)."""
    missing = [m for m in ("reset", "step") if not callable(getattr(ctx.est, m, None))]
    if missing:
        raise CheckFailed(f"missing method(s) {missing}; an estimator needs reset(spec) and step(acc, gyr, mag, dt)")
    return "reset, step" + (", estimate" if ctx.has_estimate else " (no estimate)")


def check_step_output(ctx: CheckContext) -> str:
    """Stepping gives ``(T, S, 4)`` finite unit quaternions on every recording."""
    for rec in ctx.recs:
        _validate_output(ctx.stream(rec), f"step() on {rec.name}:")
    return f"(T, S, 4) unit quaternions on {len(ctx.recs)} recording(s)"


def check_estimate_output(ctx: CheckContext) -> str:
    """``estimate`` gives ``(T, S, 4)`` finite unit quaternions on every recording."""
    for rec in ctx.recs:
        _validate_output(ctx.batch(rec), f"estimate() on {rec.name}:")
    return "(T, S, 4) unit quaternions"


def check_estimate_matches_step(ctx: CheckContext) -> str:
    """``estimate`` equals stepping over every whole recording (also with a float ``dt``)."""
    worst = 0.0
    for rec in ctx.recs:
        d = difference_up_to_sign(ctx.batch(rec), ctx.stream(rec))
        if d.max() > ctx.atol:
            raise CheckFailed(f"estimate() differs from stepping by {d.max():.3g} (> atol {ctx.atol}) on {rec.name}, "
                              f"first at {first_bad_sample(d > ctx.atol)}")  # fmt: skip
        worst = max(worst, float(d.max()))
        if np.allclose(rec.dt, rec.dt[0], rtol=0, atol=0):
            d = difference_up_to_sign(_batch(ctx.est, rec, float(rec.dt[0])), ctx.stream(rec))
            if d.max() > ctx.atol:
                raise CheckFailed(f"estimate() with a float dt differs from stepping by {d.max():.3g} on {rec.name}")
    return f"max difference {worst:.2g}"


def _causal(ctx: CheckContext, run: Callable[[Any, Recording], NDArray[np.float64]],
            ref: Callable[[Recording], NDArray[np.float64]], what: str) -> str:  # fmt: skip
    for i, rec in enumerate(ctx.recs):
        for t in (rec.n_samples // 4, rec.n_samples // 2):
            q = run(ctx.est, _perturb_after(rec, t, seed=i))
            d = difference_up_to_sign(q[: t + 1], ref(rec)[: t + 1])
            if d.max() > ctx.atol:
                k = int(np.argwhere(d > ctx.atol)[0][0])
                raise CheckFailed(f"{what} is not causal: changing inputs after sample {t} changed the output "
                                  f"at sample {k} by {d.max():.3g} on {rec.name}")  # fmt: skip
    return "inputs after t never change outputs at or before t"


def check_causality_step(ctx: CheckContext) -> str:
    """Changing the inputs after sample t changes no stepped output at or before t."""
    return _causal(ctx, _stream, ctx.stream, "step()")


def check_causality_estimate(ctx: CheckContext) -> str:
    """Changing the inputs after sample t changes no ``estimate`` output at or before t."""
    return _causal(ctx, _batch, ctx.batch, "estimate()")


#: Cut points per recording of :func:`check_causality_prefix` (one in each quarter of the recording).
PREFIX_CUTS = 4


def check_causality_prefix(ctx: CheckContext) -> str:
    """Whole-recording prefix consistency: ``estimate(x[:k]) == estimate(x)[:k]`` at seeded cut points spread
    over the whole recording (:mod:`imubench.estimators.causality`), so a look-ahead starting anywhere is caught."""
    worst = 0.0
    for rec in ctx.recs:
        full = ctx.batch(rec)
        cuts = causality.cut_points(rec.n_samples, f"check_estimator:{rec.name}", PREFIX_CUTS)

        def run(k: int, rec: Recording = rec) -> NDArray[np.float64]:
            return _batch(ctx.est, _prefix(rec, k))

        try:
            out = causality.prefix_check(run, full, cuts, f"estimate() on {rec.name}", ctx.atol)
        except causality.LookAheadError as err:
            raise CheckFailed(str(err)) from None
        worst = max(worst, out["max_abs_diff"])
    return f"estimate(x[:k]) == estimate(x)[:k] at {PREFIX_CUTS} cuts per recording (max difference {worst:.2g})"


def check_reset_determinism(ctx: CheckContext) -> str:
    """A second run after ``reset`` (with another trial in between) is identical: no leaked state, seeded."""
    for rec in ctx.recs:
        other = _perturb_after(rec, -1, seed=99)  # a different trial in between: state must not leak
        _stream(ctx.est, other)
        again = _stream(ctx.est, rec)
        d = difference_up_to_sign(again, ctx.stream(rec))
        if d.max() > ctx.atol:
            raise CheckFailed(f"a second run after reset() differs by {d.max():.3g} on {rec.name}, first at "
                              f"{first_bad_sample(d > ctx.atol)}; reset(spec) must restore the initial state and any "
                              "randomness must be seeded")  # fmt: skip
        if ctx.has_estimate:
            d = difference_up_to_sign(_batch(ctx.est, rec), ctx.batch(rec))
            if d.max() > ctx.atol:
                raise CheckFailed(f"a second estimate() after reset() differs by {d.max():.3g} on {rec.name}")
    return "identical after reset()"


def check_no_magnetometer(ctx: CheckContext) -> str:
    """Unit outputs in the magnetometer ablation (``use_magnetometer=False``, zero mag readings, as the env)."""
    for rec in ctx.recs:
        blind = dataclasses.replace(rec, spec=dataclasses.replace(rec.spec, use_magnetometer=False),
                                    mag=np.zeros_like(rec.mag))  # fmt: skip
        _validate_output(_stream(ctx.est, blind), f"step() without magnetometer on {rec.name}:")
        if ctx.has_estimate:
            _validate_output(_batch(ctx.est, blind), f"estimate() without magnetometer on {rec.name}:")
    return "unit quaternions with use_magnetometer=False and zero mag readings"


def check_no_reference(ctx: CheckContext) -> str:
    """The estimator is given, and holds, no reference data (no Trial, Dataset, file or reference array)."""
    extra = {f.name for f in dataclasses.fields(TrialSpec)} - ALLOWED_SPEC_FIELDS
    if extra:
        raise CheckFailed(f"TrialSpec carries fields {sorted(extra)} beyond {sorted(ALLOWED_SPEC_FIELDS)}")
    found = _find_reference(ctx.est, [r.quat for r in ctx.recs])
    if found:
        raise CheckFailed(f"the estimator holds reference data: {found}")
    return "given only acc, gyr, mag, dt and a TrialSpec; holds no Trial, Dataset, file or reference array"


@dataclass(frozen=True)
class Check:
    """One conformance check: its name, function, the checks it needs to have passed, and whether it is only
    meaningful for an estimator with ``estimate``."""

    name: str
    fn: Callable[[CheckContext], str]
    needs: tuple[str, ...] = ()
    needs_estimate: bool = False


#: Every check, in the order :func:`check_estimator` runs them; a third party can run any one with
#: :func:`run_check` or skip some with ``check_estimator(..., skip=[...])``.
CHECKS: tuple[Check, ...] = (
    Check("interface", check_interface),
    Check("step_output", check_step_output, ("interface",)),
    Check("estimate_output", check_estimate_output, ("interface",), needs_estimate=True),
    Check("estimate_matches_step", check_estimate_matches_step, ("step_output", "estimate_output"), True),
    Check("causality_step", check_causality_step, ("step_output",)),
    Check("causality_estimate", check_causality_estimate, ("estimate_output",), True),
    Check("causality_prefix", check_causality_prefix, ("estimate_output",), True),
    Check("reset_determinism", check_reset_determinism, ("step_output",)),
    Check("no_magnetometer", check_no_magnetometer, ("step_output",)),
    Check("no_reference", check_no_reference, ("interface",)),
)
CHECK_NAMES = tuple(c.name for c in CHECKS)


def run_check(check: Check | str, ctx: CheckContext) -> CheckResult:
    """Run one check (by :class:`Check` or name) on ``ctx``; the estimator's own exceptions are the finding."""
    if isinstance(check, str):
        found = [c for c in CHECKS if c.name == check]
        if not found:
            raise UnknownNameError.of("check", check, CHECK_NAMES)
        check = found[0]
    if check.needs_estimate and not ctx.has_estimate:
        return CheckResult(check.name, passed=False, detail="estimator has no estimate()", skipped=True)
    try:
        detail = check.fn(ctx)
    except CheckFailed as err:
        return CheckResult(check.name, passed=False, detail=str(err))
    except Exception as err:  # noqa: BLE001 - the estimator's own error is the finding
        return CheckResult(check.name, passed=False, detail=f"raised {type(err).__name__}: {err}")
    return CheckResult(check.name, passed=True, detail=detail)


def _run_checks(ctx: CheckContext, report: CheckReport, skip: tuple[str, ...] = ()) -> None:
    status: dict[str, bool] = {}
    for c in CHECKS:
        if c.name in skip:
            report.results.append(CheckResult(c.name, passed=False, detail="skipped on request", skipped=True))
            status[c.name] = False
            continue
        unmet = [n for n in c.needs if not status.get(n)]
        if c.needs_estimate and not ctx.has_estimate:
            result = CheckResult(c.name, passed=False, detail="estimator has no estimate()", skipped=True)
        elif unmet:
            why = "no usable interface" if unmet == ["interface"] else f"needs {' and '.join(unmet)} to pass"
            result = CheckResult(c.name, passed=False, detail=why, skipped=True)
        else:
            result = run_check(c, ctx)
        status[c.name] = result.passed
        report.results.append(result)


def _find_reference(obj: Any, refs: list[NDArray[Any]], depth: int = 4) -> str:
    """A path to any Trial, Dataset, h5py object, env or reference array reachable from ``obj``."""
    import h5py

    from imubench.data import Dataset, Trial

    seen: set[int] = set()

    def walk(o: Any, path: str, d: int) -> str:
        if id(o) in seen or d < 0:
            return ""
        seen.add(id(o))
        if isinstance(o, Trial | Dataset | h5py.HLObject):
            return f"{path} is a {type(o).__name__}"
        if type(o).__name__ == "TrialEnv":
            return f"{path} is a TrialEnv"
        if isinstance(o, np.ndarray):
            return f"{path} shares memory with a reference array" if any(np.shares_memory(o, r) for r in refs) else ""
        if isinstance(o, dict):
            items = [(f"{path}[{k!r}]", v) for k, v in o.items()]
        elif isinstance(o, list | tuple | set | frozenset):
            items = [(f"{path}[{i}]", v) for i, v in enumerate(o)]
        elif hasattr(o, "__dict__") and not isinstance(o, type):
            items = [(f"{path}.{k}", v) for k, v in vars(o).items()]
        else:
            return ""
        for p, v in items[:_MAX_ITEMS]:
            hit = walk(v, p, d - 1)
            if hit:
                return hit
        return ""

    return walk(obj, "estimator", depth)
