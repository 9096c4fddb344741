"""The streaming-latency probe: median and interquartile range that a few slow steps do not move, a warm-up that
keeps first-call costs out, a bounded cost for slow estimators, and old cached probes measured again."""

from __future__ import annotations

import importlib
import json
import time
from pathlib import Path

import numpy as np

from imubench.estimators.recipe import resolve_estimator
from imubench.leaderboard.rows import Row, latency_resolved, latency_tiers
from tests.test_results import make_toy_dataset

probe = importlib.import_module("imubench.harness.probe")  # the package re-exports a function of that name


class Hiccups:
    """A memoryless estimator whose every ``every``-th step sleeps ``pause_s`` (a preempted step), and whose first
    ``slow_first`` steps after construction sleep too (a first-call cost: compilation, allocation)."""

    def __init__(self, every: int = 20, pause_s: float = 0.004, slow_first: int = 0) -> None:
        self.every, self.pause_s, self.slow_first = every, pause_s, slow_first
        self.n = 0

    def reset(self, spec: object) -> None:
        self.q = None

    def step(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray, dt: float) -> np.ndarray:
        self.n += 1
        if self.n <= self.slow_first or (self.every and self.n % self.every == 0):
            time.sleep(self.pause_s)
        out = np.zeros((acc.shape[0], 4))
        out[:, 0] = 1.0
        return out


def _trial(tmp_path: Path):  # type: ignore[no-untyped-def]
    ds = make_toy_dataset(tmp_path / "toy.h5", n_test=1, n_train=0, t=60)
    return ds, ds.trial(ds.split("test")[0])


def test_median_and_iqr_ignore_a_few_slow_steps(tmp_path: Path) -> None:
    """5 % of steps preempted for 4 ms: the std is dominated by them, the median and the quartiles are not."""
    ds, trial = _trial(tmp_path)
    lat = probe.measure_latency(resolve_estimator(Hiccups()), ds, trial, n_steps=400, min_steps=400, warmup_s=0.0)
    assert lat["latency_n_steps"] == 400
    assert lat["latency_ms_q25"] <= lat["latency_ms_median"] <= lat["latency_ms_q75"]
    assert lat["latency_ms_q75"] < 1.0  # a no-op step, far below one preempted step
    assert lat["latency_ms_std"] > 0.5  # what the board used to print beside the median: the outliers' spread


def test_first_steps_are_warm_up_not_timed(tmp_path: Path) -> None:
    """The first 40 steps pay a first-call cost (2 ms each); the default warm-up keeps all of them untimed, so even
    the 95th percentile is a no-op step's (the old 20-step warm-up timed 20 of them: 10 % of its 200 steps)."""
    ds, trial = _trial(tmp_path)
    lat = probe.measure_latency(resolve_estimator(Hiccups(every=0, pause_s=0.002, slow_first=40)), ds, trial)
    assert lat["latency_warmup_steps"] >= 40
    assert lat["latency_ms_p95"] < 1.0


def test_a_slow_estimator_stops_at_the_time_budget(tmp_path: Path) -> None:
    """Every step sleeps 1 ms: timing stops at the minimum count once the budget is spent, not at n_steps; a fast
    estimator runs all n_steps within the same budget."""
    ds, trial = _trial(tmp_path)
    kw = {"n_steps": 500, "min_steps": 20, "budget_s": 0.01, "warmup": 5, "warmup_s": 0.0}
    slow = probe.measure_latency(resolve_estimator(Hiccups(every=1, pause_s=0.001)), ds, trial, **kw)
    assert 20 <= slow["latency_n_steps"] < 100
    assert slow["latency_ms_median"] >= 1.0
    fast = probe.measure_latency(resolve_estimator(Hiccups(every=0)), ds, trial, **{**kw, "budget_s": 5.0})
    assert fast["latency_n_steps"] == 500


def test_a_probe_cached_without_the_quartiles_is_measured_again(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """An old cached probe (median and std only) is not served: the new probe has the quartiles."""
    monkeypatch.setenv("IMUBENCH_HOME", str(tmp_path / "home"))
    ds, trial = _trial(tmp_path)
    spec = resolve_estimator(Hiccups(every=0))
    first = probe.probe(spec, ds, "test", stream_check=False, cache=True)
    cached = next((tmp_path / "home").rglob("_probe__test.json"))
    old = json.loads(cached.read_text())
    old["latency"] = {"latency_ms_median": 12.5, "latency_ms_std": 3.0}
    cached.write_text(json.dumps(old))
    again = probe.probe(spec, ds, "test", stream_check=False, cache=True)
    assert again["latency"]["latency_ms_median"] != 12.5 and "latency_ms_q25" in again["latency"]
    assert "latency_ms_q75" in first["latency"]
    assert probe.probe(spec, ds, "test", stream_check=False, cache=True) == json.loads(cached.read_text())


def _row(name: str, median: float, iqr: tuple[float, float], board: str = "reference", cpu: str = "cpu") -> Row:
    return Row(dataset="d", dataset_version="1", dataset_sha256="s", scale=1.0, split="test", split_sha256="x",
               n_trials=1, rank=1, name=name, version="1", family="classical", kind="baseline", qad_mean_deg=1.0,
               qad_std_deg=1.0, heading_rmse_deg=None, inclination_rmse_deg=None, latency_ms_median=median,
               latency_ms_std=None, flagged=False, date="", cpu=cpu, content_sha256="", board=board,
               latency_ms_q25=iqr[0], latency_ms_q75=iqr[1])  # fmt: skip


def test_what_the_board_can_tell_apart() -> None:
    """Overlapping IQRs are never resolved; nor is a 5 % difference with tight IQRs (a probe's median moves that
    much between runs); 20 % is, on one board and CPU; across boards or CPUs only beyond 2x."""
    a = _row("a", 0.0100, (0.0099, 0.0101))
    assert latency_resolved(a, _row("b", 0.0105, (0.0100, 0.0110))) is False  # IQRs overlap
    assert latency_resolved(a, _row("c", 0.0105, (0.0104, 0.0106))) is False  # 5 %: run-to-run spread
    assert latency_resolved(a, _row("d", 0.0120, (0.0119, 0.0121))) is True
    assert latency_resolved(a, _row("e", 0.0150, (0.0149, 0.0151), board="local")) is False
    assert latency_resolved(a, _row("f", 0.0150, (0.0149, 0.0151), cpu="other")) is False
    assert latency_resolved(a, _row("g", 0.0250, (0.0249, 0.0251), board="local")) is True
    assert latency_resolved(a, Row(**{**a.__dict__, "latency_ms_q25": None})) is None  # timed before quartiles
    rows = [a, _row("c", 0.0105, (0.0104, 0.0106)), _row("d", 0.0120, (0.0119, 0.0121)),
            _row("h", 0.0125, (0.0124, 0.0126)), _row("old", 0.001, (0.0, 0.0))]  # fmt: skip
    rows[-1].latency_ms_q25 = rows[-1].latency_ms_q75 = None
    tiers = latency_tiers(rows)
    assert [tiers.get(id(r)) for r in rows] == [1, 1, 2, 2, None]
