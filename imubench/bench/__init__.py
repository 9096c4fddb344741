"""Speed benchmarks, one job each: the classical baselines against their peers (:mod:`~imubench.bench.classical`,
whose names are importable from here), the learned baselines (:mod:`~imubench.bench.learned`) and the
environment's own overhead per step (:mod:`~imubench.bench.overhead`)."""

from __future__ import annotations

from imubench.bench.classical import BASELINES, COLUMNS, bench_signal, format_bench, ratios, run_bench

__all__ = ["BASELINES", "COLUMNS", "bench_signal", "format_bench", "ratios", "run_bench"]
