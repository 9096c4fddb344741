"""Maintainer tool: the per-trial offset oracle beside what the slow offset path recovers (report only).

    python -m baselines.cff.offset_oracle synth-ergowear [--model lstm-mi-detach] [--split test]

For every trial of the split and every segment, the **oracle offset** is the one rotation ``o`` (segment side)
that best maps the filter's output onto the reference over the whole trial, the sign-aligned chordal mean of
``q_filter* ⊗ q_ref`` (it knows the reference: no estimator can use it). Printed, in degrees: how far ``o`` is
from the identity, from the network's learned constant ``exp(c)`` and from the slow path's final offset
``exp(c + m_T)`` (means over trials and segments), and the pooled QAD of the filter, of ``q_filter ⊗ o`` (the
oracle estimator) and of the shipped hybrid. Quaternions ``(w, x, y, z)``, segment→NWU world.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from imubench import rotations_torch as rt
from imubench.metrics import qad


def oracle_offset(q_filter: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """``(S, 4)``: per segment, the sign-aligned normalised mean of ``q_filter* ⊗ q_ref`` over the finite samples
    of ``q_ref`` (``(T, S, 4)`` each)."""
    ok = np.isfinite(q_ref).all(-1)
    err = rt.multiply(rt.conjugate(torch.from_numpy(q_filter)), torch.from_numpy(np.nan_to_num(q_ref))).numpy()
    out = np.tile([1.0, 0.0, 0.0, 0.0], (q_filter.shape[1], 1))
    for s in range(q_filter.shape[1]):
        e = err[ok[:, s], s]
        if len(e):
            e = e * np.where(e @ e.mean(0) < 0, -1.0, 1.0)[:, None]
            m = e.mean(0)
            out[s] = m / np.linalg.norm(m)
    return out


def measure(dataset: str, model: str = "lstm-mi-detach", split: str = "test") -> dict[str, float]:
    """The figures above for the shipped weights of ``model`` (which needs the slow offset path) on ``split``."""
    import baselines  # noqa: F401  (registers the estimators)
    import imubench
    from imubench.estimators import TrialSpec

    ds = imubench.load_dataset(dataset)
    est = imubench.make_estimator(model)
    est.reset(TrialSpec(tuple(ds.segments), ds.fs, ds.name))
    module = est._module
    if getattr(module, "offset_tau", None) is None:
        raise SystemExit(f"{model}'s shipped network has no slow offset path")
    with torch.no_grad():
        const = rt.from_rotvec(module.offset()).numpy()
    angles: dict[str, list[float]] = {"oracle_vs_identity": [], "oracle_vs_constant": [], "oracle_vs_slow": []}
    sums = {"filter": 0.0, "oracle": 0.0, "hybrid": 0.0}
    n = 0
    for tid in ds.split(split):
        tr = ds.trial(tid)
        acc, gyr, mag, dt = (np.asarray(x, np.float64) for x in (tr.acc, tr.gyr, tr.mag, tr.dt()))
        q_f = est.prepare(acc, gyr, mag, dt)["q_filter"]
        inputs = {k: torch.from_numpy(np.ascontiguousarray(v))[None] for k, v in
                  {"acc": acc, "gyr": gyr, "mag": mag, "dt": dt, "q_filter": q_f}.items()}  # fmt: skip
        inputs["valid"] = torch.ones(1, len(dt), dtype=torch.bool)
        with torch.no_grad():
            q, state = module(inputs, None)
            num, den = state["slow"]
            slow = rt.from_rotvec(num[0] / den[0] + module.offset()).numpy()
        ref = np.asarray(tr.quat, np.float64)
        o = oracle_offset(q_f, ref)
        angles["oracle_vs_identity"] += list(np.degrees(qad(o, np.array([1.0, 0.0, 0.0, 0.0]))))
        angles["oracle_vs_constant"] += list(np.degrees(qad(o, const)))
        angles["oracle_vs_slow"] += list(np.degrees(qad(o, slow)))
        ok = np.isfinite(ref).all(-1)
        q_or = rt.multiply(torch.from_numpy(q_f), torch.from_numpy(o)).numpy()
        for key, est_q in (("filter", q_f), ("oracle", q_or), ("hybrid", q[0].numpy())):
            sums[key] += float(np.degrees(qad(est_q[ok], ref[ok])).sum())
        n += int(ok.sum())
    return {**{k: float(np.mean(v)) for k, v in angles.items()}, **{f"qad_{k}": v / n for k, v in sums.items()}}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dataset")
    parser.add_argument("--model", default="lstm-mi-detach")
    parser.add_argument("--split", default="test")
    args = parser.parse_args(argv)
    for key, value in measure(args.dataset, args.model, args.split).items():
        print(f"{key:20s} {value:6.2f} deg")


if __name__ == "__main__":
    main()
