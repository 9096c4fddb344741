"""Write, register, check and run your own estimator.

Run it with ``python examples/my_estimator.py`` (it generates the small synthetic MTw Awinda dataset
under ``$IMUBENCH_HOME`` on first use). Steps:

1. a tiny estimator: TRIAD (accelerometer + magnetometer) start, then gyroscope integration;
2. register it under a name with its metadata;
3. prove it honours the contract with ``imubench.check_estimator``;
4. drive it through a gymnasium env on one trial and print its QAD.

Conventions: quaternions ``(w, x, y, z)`` rotating segment to the NWU world; acc in g, gyr in rad/s,
mag normalised; ``(S, 3)`` arrays per step, ``(T, S, 3)`` for a whole trial.
"""

from __future__ import annotations

import sys
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

import imubench
from imubench import rotations as rot
from imubench.estimators import BaseEstimator, TrialSpec


@imubench.register_estimator("example-gyro-triad", version="0.1", family="user", reference="examples/my_estimator.py")
class GyroTriad(BaseEstimator):
    """TRIAD orientation at the first sample, then pure gyroscope integration (drifts by design)."""

    def __init__(self) -> None:
        self._q: NDArray[np.float64] | None = None

    def reset(self, spec: TrialSpec) -> None:
        self.spec = spec
        self._q = None

    def _start(self, acc: NDArray[Any], mag: NDArray[Any]) -> NDArray[np.float64]:
        assert self.spec is not None
        acc = np.asarray(acc, dtype=np.float64)
        mag = np.asarray(mag, dtype=np.float64)
        if self.spec.use_magnetometer and np.all(np.linalg.norm(np.cross(acc, mag), axis=-1) > 1e-6):
            return rot.from_acc_mag(acc, mag)
        if np.all(np.linalg.norm(acc, axis=-1) > 1e-6):
            return rot.from_acc(acc)  # tilt only, heading 0
        return rot.identity((acc.shape[0],))

    def step(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: float) -> NDArray[np.float64]:
        """``(S, 3)`` readings and ``dt`` seconds -> ``(S, 4)`` orientations."""
        if self._q is None:
            self._q = self._start(acc, mag)
        else:
            # gyr at sample k is the body rate over (k-1, k]: rotate by it in the segment frame.
            self._q = rot.normalize(rot.multiply(self._q, rot.from_rotvec(np.asarray(gyr, np.float64) * dt)))
        return self._q.copy()

    def estimate(self, acc: NDArray[Any], gyr: NDArray[Any], mag: NDArray[Any], dt: Any) -> NDArray[np.float64]:
        """Whole trial ``(T, S, 3)`` -> ``(T, S, 4)``; the same arithmetic as stepping."""
        t = acc.shape[0]
        dts = np.broadcast_to(np.asarray(dt, dtype=np.float64), (t,))
        out = np.empty((t, acc.shape[1], 4))
        for k in range(t):
            out[k] = self.step(acc[k], gyr[k], mag[k], float(dts[k]))
        return out


def run_episode(env_id: str, **make_kwargs: Any) -> float:
    """Drive ``example-gyro-triad`` through one episode of ``env_id``; returns the mean QAD in degrees."""
    env = gymnasium.make(env_id, **make_kwargs)
    est = imubench.make_estimator("example-gyro-triad")
    obs, info = env.reset(seed=0)
    est.reset(info["trial_spec"])  # segments, fs, dataset, use_magnetometer; never the reference
    truncated = terminated = False
    while not (truncated or terminated):
        q = est.step(obs["acc"], obs["gyr"], obs["mag"], float(obs["dt"][0]))
        obs, reward, terminated, truncated, info = env.step(q)
    env.close()
    summary = info["summary"]
    print(f"{env_id} trial {summary['trial']}: QAD {summary['qad_mean_deg']:.2f} ± {summary['qad_std_deg']:.2f} deg "
          f"over {summary['n_samples']} samples")  # fmt: skip
    return float(summary["qad_mean_deg"])


def main(env_id: str = "imubench:imubench/SynthMTwAwinda-v0", **make_kwargs: Any) -> float:
    """Check the estimator, then run it on one trial of ``env_id`` (default: small synthetic MTw Awinda)."""
    report = imubench.check_estimator("example-gyro-triad")  # raises EstimatorCheckError on any failure
    print(report)
    kwargs = make_kwargs or {"split": "test", "trials": 1}
    if not make_kwargs and "Synth" in env_id:
        kwargs["scale"] = "small"  # a few seconds to generate; drop it for the full-size dataset
    return run_episode(env_id, **kwargs)


if __name__ == "__main__":
    main(*sys.argv[1:2])
