"""Why the feedback CFF networks diverge, measured: ``python tools/feedback_study.py [--dataset D]``.

For each stabiliser setting it trains ``lstm-mg-feedback``'s network for a few optimiser steps on training windows
(the pipeline's loss, clipping and optimiser) and records, per step: the loss, the gradient norm before
clipping, the largest residual angle, the gain; then the validation QAD on held-out windows, and how far the
fed-back state has drifted from the plain filter. It also measures the gradient reaching the state at each time
step, ``|∂L/∂q_t|`` over a window, and the filter's own step Jacobian ``|∂q_{t+1}/∂q_t|`` (how strongly an error
in the state is propagated), for the paper's gain and larger ones.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

import numpy as np
import torch

from baselines.cff.networks import FeedbackCFF
from baselines.filters.madgwick_torch import madgwick_sequence, madgwick_step
from imubench import rotations_torch as rt
from imubench.training import TrainConfig
from imubench.training.data import batches, cut_windows, load_split
from imubench.training.estimator import segment_set
from imubench.training.layers import initial_orientation
from imubench.training.losses import qad_loss

SETTINGS: dict[str, dict[str, Any]] = {
    "paper (unbounded, full BPTT, fixed gain)": {"max_angle_deg": None, "tbptt": None, "learn_gain": False},
    "bounded 5 deg": {"max_angle_deg": 5.0, "tbptt": None, "learn_gain": False},
    "bounded 5 deg + TBPTT 20": {"max_angle_deg": 5.0, "tbptt": 20, "learn_gain": False},
    "bounded 0.5 deg + TBPTT 20 + learned gain": {"max_angle_deg": 0.5, "tbptt": 20, "learn_gain": True},
    "bounded 0.1 deg + TBPTT 20 + learned gain": {"max_angle_deg": 0.1, "tbptt": 20, "learn_gain": True},
    "bounded 0.04 deg (beta*dt) + TBPTT 20 + learned gain": {"max_angle_deg": 0.04, "tbptt": 20, "learn_gain": True},
}


def _module(segments: tuple[str, ...], s: dict[str, Any], hidden: int) -> FeedbackCFF:
    max_angle = None if s["max_angle_deg"] is None else math.radians(s["max_angle_deg"])
    return FeedbackCFF("lstm", len(segments), segment_set(segments).parents, hidden, 16, 0.2, 0.041,
                       s["learn_gain"], max_angle, s["tbptt"]).double()  # fmt: skip


def _as64(batch: Any) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]:
    inputs = {k: (v.double() if v.is_floating_point() else v) for k, v in batch.inputs.items()}
    return inputs, batch.target.double(), batch.target_valid


def filter_jacobian(items: list[Any], betas: tuple[float, ...] = (0.041, 0.1, 0.5), n: int = 300) -> list[dict]:
    """Spectral norm of ``∂q_{t+1}/∂q_t`` of the Madgwick step along a trial (segment 0), per gain."""
    tr = max(items, key=lambda i: i.n_samples)
    n = min(n, tr.n_samples)
    acc, gyr, mag = (x[:n, 0].double() for x in (tr.acc, tr.gyr, tr.mag))
    dt = tr.dt[:n].double()
    rows = []
    for beta in betas:
        with torch.no_grad():
            q0 = initial_orientation(acc[:1], mag[:1])[0]
            qs = madgwick_sequence(acc[:, None], gyr[:, None], mag[:, None], dt, q0[None], beta)[:, 0]
        norms = []
        for t in range(1, n):
            jac = torch.autograd.functional.jacobian(
                lambda q, t=t, beta=beta: madgwick_step(q, acc[t], gyr[t], mag[t], dt[t], beta), qs[t - 1]
            )
            # Restricted to the tangent space of unit quaternions (the radial direction is normalised away).
            norms.append(float(torch.linalg.matrix_norm(jac, ord=2)))
        a = np.asarray(norms)
        rows.append({"beta": beta, "median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
                     "max": float(a.max()), "share_above_1": float(np.mean(a > 1.0 + 1e-9))})  # fmt: skip
    return rows


def state_gradients(module: FeedbackCFF, inputs: dict[str, torch.Tensor], target: torch.Tensor,
                    valid: torch.Tensor) -> list[float]:  # fmt: skip
    """``|∂L/∂q_t|`` (mean over the batch) for every step of a window, L the window's QAD loss."""
    record: list[dict[str, torch.Tensor]] = []
    module.train()
    pred, _ = module(inputs, None, record=record)
    qad_loss(pred, target, valid).backward()
    return [float(r["q"].grad.norm(dim=-1).mean()) if r["q"].grad is not None else 0.0 for r in record]


def run(dataset: str, steps: int, window: int, batch_size: int, hidden: int, n_trials: int) -> dict[str, Any]:
    import imubench

    torch.set_num_threads(1)
    ds = imubench.load_dataset(dataset)
    segs = tuple(ds.segments)
    train_items = cut_windows(load_split(ds, "train")[:n_trials], window)
    val_items = cut_windows(load_split(ds, "val")[: max(2, n_trials // 4)], window)
    cfg = TrainConfig()
    out: dict[str, Any] = {"dataset": dataset, "window": window, "batch_size": batch_size, "steps": steps,
                           "hidden": hidden, "beta_dt_deg": math.degrees(0.041 / ds.fs)}  # fmt: skip
    out["filter_jacobian"] = filter_jacobian(train_items)
    gen = torch.Generator().manual_seed(0)
    train_batches = batches(train_items, batch_size, generator=gen)
    val_batches = batches(val_items, 64)
    results = []
    for label, s in SETTINGS.items():
        torch.manual_seed(0)
        module = _module(segs, s, hidden)
        opt = torch.optim.AdamW(module.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        inputs, target, valid = _as64(train_batches[0])
        grad_t0 = state_gradients(module, inputs, target, valid)
        log = []
        t0 = time.perf_counter()
        for k in range(steps):
            inputs, target, valid = _as64(train_batches[k % len(train_batches)])
            module.train()
            record: list[dict[str, torch.Tensor]] = []
            pred, _ = module(inputs, None, record=record)
            loss = qad_loss(pred, target, valid)
            opt.zero_grad(set_to_none=True)
            if not torch.isfinite(loss):
                log.append({"step": k + 1, "loss": float(loss)})
                break
            loss.backward()
            gnorm = float(torch.nn.utils.clip_grad_norm_(module.parameters(), math.inf))
            torch.nn.utils.clip_grad_value_(module.parameters(), cfg.clip_value)
            opt.step()
            r_max = max(float(torch.linalg.vector_norm(r["r"].detach(), dim=-1).max()) for r in record)
            log.append({"step": k + 1, "loss_deg": math.degrees(float(loss)), "grad_norm": gnorm,
                        "max_residual_deg": math.degrees(r_max), "beta": float(module.beta.detach())})  # fmt: skip
        seconds = time.perf_counter() - t0
        module.eval()
        qad_sum = n_sum = drift_sum = 0.0
        with torch.no_grad():
            for b in val_batches:
                inputs, target, valid = _as64(b)
                pred, _ = module(inputs, None)
                n = float(valid.sum())
                qad_sum += float(qad_loss(pred, target, valid)) * n
                n_sum += n
                plain = madgwick_sequence(
                    inputs["acc"],
                    inputs["gyr"],
                    inputs["mag"],
                    inputs["dt"],
                    initial_orientation(inputs["acc"][:, 0], inputs["mag"][:, 0]),
                    0.041,
                )
                drift_sum += float(rt.qad(pred[:, -1], plain[:, -1]).mean()) * n
        inputs, target, valid = _as64(train_batches[0])
        grad_t1 = state_gradients(module, inputs, target, valid)
        results.append({
            "setting": label, **s, "seconds": seconds, "log": log,
            "val_qad_deg": math.degrees(qad_sum / max(n_sum, 1)),
            "drift_from_filter_deg_at_window_end": math.degrees(drift_sum / max(n_sum, 1)),
            "state_grad_untrained": grad_t0, "state_grad_trained": grad_t1,
        })  # fmt: skip
        last = log[-1]
        res = results[-1]
        print(f"{label:<45} val {res['val_qad_deg']:6.2f} deg  drift {res['drift_from_filter_deg_at_window_end']:6.2f} "
              f"deg  last: {json.dumps(last)}  {seconds:.0f} s", flush=True)  # fmt: skip
    # The plain filter on the same validation windows, for reference.
    qad_sum = n_sum = 0.0
    with torch.no_grad():
        for b in val_batches:
            inputs, target, valid = _as64(b)
            plain = madgwick_sequence(
                inputs["acc"],
                inputs["gyr"],
                inputs["mag"],
                inputs["dt"],
                initial_orientation(inputs["acc"][:, 0], inputs["mag"][:, 0]),
                0.041,
            )
            n = float(valid.sum())
            qad_sum += float(qad_loss(plain, target, valid)) * n
            n_sum += n
    out["filter_val_qad_deg"] = math.degrees(qad_sum / max(n_sum, 1))
    out["results"] = results
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--dataset", default="synth-mtwawinda")
    p.add_argument("--steps", type=int, default=25)
    p.add_argument("--window", type=int, default=120)
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--hidden", type=int, default=32)
    p.add_argument("--trials", type=int, default=16, help="training trials used (windows of these)")
    p.add_argument("--out", help="write the measurements as JSON here")
    a = p.parse_args(argv)
    res = run(a.dataset, a.steps, a.window, a.batch_size, a.hidden, a.trials)
    print(f"filter alone on the same validation windows: {res['filter_val_qad_deg']:.2f} deg; beta*dt = "
          f"{res['beta_dt_deg']:.4f} deg per step")  # fmt: skip
    for row in res["filter_jacobian"]:
        print(f"filter step Jacobian |dq_t+1/dq_t| at beta {row['beta']}: median {row['median']:.4f}, p99 "
              f"{row['p99']:.4f}, max {row['max']:.3g}, share > 1: {row['share_above_1']:.3f}")  # fmt: skip
    if a.out:
        from imubench.io import atomic_write_json

        atomic_write_json(a.out, res)


if __name__ == "__main__":
    main()
