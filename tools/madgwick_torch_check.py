"""Measure the torch Madgwick twin against the numba kernel: agreement on full trials and batched speed.

``python tools/madgwick_torch_check.py [--datasets synth-mtwawinda synth-ergowear] [--device cpu]``

Agreement: the longest test trial of each dataset (the default scale, generated on first use), float64, the
same TRIAD start and inputs, for the MARG, IMU and rejection variants: the largest QAD between the two
outputs (rad). Speed: milliseconds per time step for ``B`` sequences of ``S`` segments, no-grad forward and
forward + backward, beside the numba kernel on the same ``B·S`` filters.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from baselines.filters.base import initial_orientation
from baselines.filters.madgwick import madgwick
from baselines.filters.madgwick_torch import madgwick_sequence

VARIANTS = {"marg": {"use_mag": True}, "imu": {"use_mag": False}, "marg-reject": {"use_mag": True, "band": (0.9, 1.1)}}


def agreement(dataset: str, device: str) -> list[dict[str, object]]:
    """Max QAD (rad) twin vs numba over the longest test trial of ``dataset``, one row per variant."""
    import imubench
    from imubench.metrics import qad

    ds = imubench.load_dataset(dataset)
    tid = max(ds.split("test"), key=lambda t: ds.trial(t).acc.shape[0])
    tr = ds.trial(tid)
    acc, gyr, mag = (np.asarray(x, np.float64) for x in (tr.acc, tr.gyr, tr.mag))
    dt = tr.dt()
    q0 = initial_orientation(acc[0], mag[0], True)
    rows = []
    for label, kw in VARIANTS.items():
        ref = madgwick(acc, gyr, mag, dt, q0, beta=0.041, **kw)  # type: ignore[arg-type]
        with torch.no_grad():
            ins = [torch.from_numpy(x).to(device) for x in (acc, gyr, mag, dt)]
            out = madgwick_sequence(*ins, torch.from_numpy(q0).to(device), 0.041, **kw)  # type: ignore[arg-type]
        rows.append({"dataset": dataset, "trial": tid, "T": acc.shape[0], "S": acc.shape[1], "variant": label,
                     "max_qad_rad": float(np.max(qad(out.cpu().numpy(), ref)))})  # fmt: skip
    return rows


def speed(b: int, s: int, t: int, dtype: torch.dtype, device: str) -> dict[str, object]:
    """ms per time step for ``(B, T, S)`` sequences: no-grad forward, forward + backward, and numba on B·S."""
    rng = np.random.default_rng(0)
    acc = rng.normal(size=(b, t, s, 3)) + np.array([0, 0, 1.0])
    gyr = rng.normal(size=(b, t, s, 3))
    mag = rng.normal(size=(b, t, s, 3))
    q0 = np.tile(np.array([1.0, 0, 0, 0]), (b, s, 1))
    ins = [torch.as_tensor(x, dtype=dtype, device=device) for x in (acc, gyr, mag)]
    q0_t = torch.as_tensor(q0, dtype=dtype, device=device)

    def sync() -> None:
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    with torch.no_grad():
        madgwick_sequence(*(x[:, :5] for x in ins), 1 / 60, q0_t, 0.041)  # warm-up
        sync()
        t0 = time.perf_counter()
        madgwick_sequence(*ins, 1 / 60, q0_t, 0.041)
        sync()
        fwd = (time.perf_counter() - t0) / t
    beta = torch.tensor(0.041, dtype=dtype, device=device, requires_grad=True)
    acc_g = ins[0].clone().requires_grad_()
    t0 = time.perf_counter()
    madgwick_sequence(acc_g, ins[1], ins[2], 1 / 60, q0_t, beta).square().sum().backward()
    sync()
    bwd = (time.perf_counter() - t0) / t
    flat = [np.ascontiguousarray(x.transpose(1, 0, 2, 3).reshape(t, b * s, 3)) for x in (acc, gyr, mag)]
    madgwick(*(f[:5] for f in flat), 1 / 60, q0.reshape(b * s, 4), beta=0.041)  # compile / load the kernel
    t0 = time.perf_counter()
    madgwick(*flat, 1 / 60, q0.reshape(b * s, 4), beta=0.041)
    numba_ms = (time.perf_counter() - t0) / t
    return {"B": b, "S": s, "T": t, "dtype": str(dtype).removeprefix("torch."), "device": device,
            "fwd_ms_per_step": 1e3 * fwd, "fwd_bwd_ms_per_step": 1e3 * bwd,
            "numba_ms_per_step": 1e3 * numba_ms}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--datasets", nargs="*", default=["synth-mtwawinda", "synth-ergowear"])
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--batches", nargs="*", type=int, default=[1, 16, 64])
    p.add_argument("--steps", type=int, default=600)
    a = p.parse_args()
    from tabulate import tabulate

    rows = [r for d in a.datasets for r in agreement(d, a.device)]
    print(tabulate(rows, headers="keys", floatfmt=".3g"))
    print(f"\ntorch {torch.__version__}, {torch.get_num_threads()} threads, device {a.device}")
    rows = [speed(b, 17, a.steps, dt, a.device) for dt in (torch.float32, torch.float64) for b in a.batches]
    print(tabulate(rows, headers="keys", floatfmt=".3g"))


if __name__ == "__main__":
    main()
