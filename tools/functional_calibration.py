"""Maintainer diagnostic: can joint-axis (functional) calibration observe the per-subject offset on MTw? (report only)

    python tools/functional_calibration.py synth-mtwawinda [--seeds 0] [--min-rate 1.5] [--min-samples 300]

For each trial, every two-axis joint of the body model whose axes are fixed in the segments (stern–shoulder
``x``/``z``, elbow ``z``/``y``, wrist ``x``/``z``, ankle ``y``/``x``: the first axis fixed in the parent, the second in
the child) constrains the relative angular velocity ``w_rel = R_pc w_c - w_p`` to the plane of the two axes:
``w_rel · (a × R_pc b) = 0``, with ``R_pc`` the relative orientation of the two sensors from `madgwick-marg`. The two
axes are fitted in the sensor frames by least squares on the normalised residual over the samples where
``|w_rel|`` exceeds ``--min-rate`` (rad/s; slow samples are dominated by skin motion and gyro bias), when there are
at least ``--min-samples`` of them. Each fitted segment gets the rotation that carries its nominal axes onto the
fitted ones (Wahba, or the shortest arc for one axis), **replacing** `madgwick-marg-const`'s learned constant for
that segment; the other segments keep the constant.

This is a whole-trial (non-causal) upper bound of what a causal running estimate could reach. It prints the pooled
QAD per segment of the filter, of the constant, of "constant + axes" and of the per-trial oracle offset, and per
subject the differences, and by kind of trial how far the limb gyros are from the bones' angular velocity.
Quaternions ``(w, x, y, z)``, segment→NWU world.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import least_squares

from imubench import rotations as R
from imubench.metrics import qad

X, Y, Z = np.eye(3)
#: (parent, child, parent-fixed axis, child-fixed axis) in segment frames, from the simulator's body model.
JOINTS = [
    (p.format(side=side), c.format(side=side), a, b)
    for side in ("right", "left")
    for p, c, a, b in (
        ("stern", "{side}_shoulder", X, Z),
        ("{side}_upper_arm", "{side}_forearm", Z, Y),
        ("{side}_forearm", "{side}_hand", X, Z),
        ("{side}_lower_leg", "{side}_foot", Y, X),
    )
]


def _tangent_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.eye(3)[np.argmin(np.abs(u))]
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _unit(u0: np.ndarray, basis: tuple[np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    v = u0 + x[0] * basis[0] + x[1] * basis[1]
    return v / np.linalg.norm(v)


def fit_joint_axes(w_rel: np.ndarray, r_pc: np.ndarray, a0: np.ndarray, b0: np.ndarray) -> tuple[np.ndarray, ...]:
    """Axes ``a`` (parent sensor frame) and ``b`` (child sensor frame) of a two-axis joint from ``w_rel`` ``(T, 3)``
    (rad/s, parent frame) and ``r_pc`` ``(T, 3, 3)`` (child→parent), started at the nominal ``a0``, ``b0``. The
    residual is normalised by ``|a × R_pc b|``, without which ``a ∥ R_pc b`` is a spurious minimum."""
    pa, pb = _tangent_basis(a0), _tangent_basis(b0)

    def residual(x: np.ndarray) -> np.ndarray:
        a, b = _unit(a0, pa, x[:2]), _unit(b0, pb, x[2:])
        n = np.cross(a[None], np.einsum("tij,j->ti", r_pc, b))
        return np.einsum("ti,ti->t", w_rel, n) / (np.linalg.norm(n, axis=-1) + 1e-9)

    x = least_squares(residual, np.zeros(4), method="lm").x
    return _unit(a0, pa, x[:2]), _unit(b0, pb, x[2:])


def axis_corrections(q_filter: np.ndarray, gyr: np.ndarray, segments: list[str], min_rate: float,
                     min_samples: int) -> dict[int, np.ndarray]:  # fmt: skip
    """Per fitted segment index, the segment→sensor rotation ``(4,)`` that carries the nominal joint axes onto
    the fitted ones; ``q_filter`` ``(T, S, 4)``, ``gyr`` ``(T, S, 3)`` rad/s."""
    pairs: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for parent, child, a0, b0 in JOINTS:
        if parent not in segments or child not in segments:
            continue
        p, c = segments.index(parent), segments.index(child)
        r_pc = R.to_matrix(R.multiply(R.conjugate(q_filter[:, p]), q_filter[:, c]))
        w_rel = np.einsum("tij,tj->ti", r_pc, gyr[:, c]) - gyr[:, p]
        fast = np.linalg.norm(w_rel, axis=-1) > min_rate
        if fast.sum() < min_samples:
            continue
        a, b = fit_joint_axes(w_rel[fast][::2], r_pc[fast][::2], a0, b0)
        pairs.setdefault(p, []).append((a0, a))
        pairs.setdefault(c, []).append((b0, b))
    out = {}
    for s, pr in pairs.items():
        nominal, fitted = np.array([n for n, _ in pr]), np.array([f for _, f in pr])
        if np.linalg.matrix_rank(nominal, tol=0.1) < 2:
            out[s] = R.from_two_vectors(nominal.mean(0), fitted.mean(0))
        else:
            out[s] = R.from_matrix(best_rotation(fitted, nominal))
    return out


def best_rotation(target: np.ndarray, source: np.ndarray) -> np.ndarray:
    """The rotation matrix ``M`` minimising ``sum |target_i - M source_i|²`` over paired rows ``(N, 3)`` (Wahba's
    problem, by SVD with the reflection removed)."""
    u, _, vt = np.linalg.svd(target.T @ source)
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt


def rate_mismatch(gyr: np.ndarray, q_ref: np.ndarray, fs: float) -> np.ndarray:
    """Per segment, RMS of the gyro minus the bone's angular velocity (from the reference, after the best fixed
    rotation between the two frames) over the RMS of the bone's: skin motion and bias, as a share ``(S,)``."""
    w = R.angular_velocity(q_ref, fs)
    out = np.empty(gyr.shape[1])
    for s in range(gyr.shape[1]):
        m = best_rotation(w[:, s], gyr[:, s])
        out[s] = np.sqrt(((w[:, s] - gyr[:, s] @ m.T) ** 2).sum(-1).mean() / (w[:, s] ** 2).sum(-1).mean())
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dataset", nargs="?", default="synth-mtwawinda")
    parser.add_argument("--seeds", default="0", help="comma-separated dataset seeds; seeds > 0 read their test file")
    parser.add_argument("--min-rate", type=float, default=1.5)
    parser.add_argument("--min-samples", type=int, default=300)
    parser.add_argument("--base", choices=("marg", "imu"), default="marg", help="madgwick-marg or madgwick-imu")
    parser.add_argument(
        "--on-reference",
        action="store_true",
        help="fit on the reference orientations and rates instead (the fit's own error)",
    )
    args = parser.parse_args(argv)

    import baselines  # noqa: F401  (registers the estimators)
    import imubench
    from baselines.cff.offset_oracle import oracle_offset
    from imubench.estimators import TrialSpec, make_estimator, run_trial
    from imubench.harness import trial_spec

    ds0 = imubench.load_dataset(args.dataset)
    segments = list(ds0.segments)
    hybrid = make_estimator({"marg": "lstm-mg-detach", "imu": "lstm-mi-detach"}[args.base])  # its `prepare`: the filter
    hybrid.reset(TrialSpec(tuple(segments), ds0.fs, ds0.name))
    const = make_estimator(f"madgwick-{args.base}-const")
    labels = ("filter", "constant", "constant + axes", "oracle offset")
    sums, count, fitted = np.zeros((4, len(segments))), 0, np.zeros(len(segments), int)
    by_subject: dict[tuple[int, str], np.ndarray] = {}
    mismatch: dict[str, list[float]] = {}
    limbs = [i for i, s in enumerate(segments) if any(w in s for w in ("arm", "hand", "leg", "foot"))]
    for seed in (int(s) for s in args.seeds.split(",")):
        ds = ds0 if seed == 0 else imubench.load_dataset(args.dataset, seed=seed, split_only="test", generate=False)
        for tid in ds.split("test"):
            tr = ds.trial(tid)
            acc, gyr, mag, dt = (np.asarray(x, np.float64) for x in (tr.acc, tr.gyr, tr.mag, tr.dt()))
            q_f = hybrid.prepare(acc, gyr, mag, dt)["q_filter"]
            ref = np.asarray(tr.quat, np.float64)
            if args.on_reference:  # the fitted rotations should then be the identity
                found = axis_corrections(ref, R.angular_velocity(ref, ds.fs), segments, args.min_rate,
                                         args.min_samples)  # fmt: skip
                print(tid, {segments[k]: round(float(np.degrees(qad(d, R.identity()))), 1) for k, d in found.items()})
                continue
            q_c = run_trial(const, tr.acc, tr.gyr, tr.mag, tr.dt(), trial_spec(ds, tr)).astype(np.float64)
            q_ca = q_c.copy()
            for s, d in axis_corrections(q_f, gyr, segments, args.min_rate, args.min_samples).items():
                q_ca[:, s] = R.multiply(q_f[:, s], d)
                fitted[s] += 1
            mismatch.setdefault(tr.sequence, []).append(float(rate_mismatch(gyr, ref, ds.fs)[limbs].mean()))
            row = by_subject.setdefault((seed, tr.subject), np.zeros(5))
            for k, q in enumerate((q_f, q_c, q_ca, R.multiply(q_f, oracle_offset(q_f, ref)[None]))):
                err = np.degrees(qad(q, ref))
                sums[k] += err.sum(0)
                row[k] += err.sum()
            row[4] += err.size
            count += len(ref)
    if args.on_reference:
        return
    print("segment            " + " ".join(f"{s[:11]:>11s}" for s in segments))
    print("trials fitted      " + " ".join(f"{n:11d}" for n in fitted))
    for k, label in enumerate(labels):
        pooled = sums[k].sum() / count / len(segments)
        print(f"{label:18s} " + " ".join(f"{v:11.2f}" for v in sums[k] / count) + f"   pooled {pooled:.2f}")
    print("\nper subject, pooled QAD differences (deg): constant - filter, constant + axes - constant")
    for (seed, subject), v in by_subject.items():
        q = v[:4] / v[4]
        print(f"  seed {seed} {subject}: {q[1] - q[0]:+.2f}  {q[2] - q[1]:+.2f}")
    print("\nlimb gyros against the bone's angular velocity, RMS share of the difference, by kind of trial:")
    print("  " + ", ".join(f"{k} {np.mean(v):.2f}" for k, v in mismatch.items()))


if __name__ == "__main__":
    main()
