"""Speed benchmarks (``imubench bench``): the classical baselines against their peers
(:mod:`~imubench.bench.classical`, whose names are importable from here) and the learned baselines' step
(:mod:`~imubench.bench.learned`). The environment's own cost per step is a maintainer measurement,
``python tools/env_overhead.py``."""

from __future__ import annotations

from imubench.bench.classical import BASELINES, COLUMNS, bench_signal, format_bench, ratios, run_bench

__all__ = ["BASELINES", "COLUMNS", "bench_signal", "format_bench", "ratios", "run_bench"]
