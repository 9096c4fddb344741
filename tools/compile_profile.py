"""Where a fresh clone's first numba compile goes: core-seconds per compiled function, while probing estimators.

    NUMBA_CACHE_DIR=$(mktemp -d) python tools/compile_profile.py [-d synth-mtwawinda] [ESTIMATOR ...]

Runs the harness's probe (stream check + latency on the split's first test trial) for each estimator (default:
every registered baseline) in one process and prints, per numba function, the CPU time of its compiles less the
time of the functions compiled inside it, and every function compiled for more than one signature (each is a
second compile). With an empty ``NUMBA_CACHE_DIR`` this is what ``imubench run-baselines`` pays on a fresh clone
in its "stream check + latency" phase (there spread over the workers); with a warm cache it shows nothing.
"""

from __future__ import annotations

import argparse
import collections
import gc
import time

from numba.core import event
from numba.core.registry import CPUDispatcher


class ExclusiveCompileTime(event.Listener):
    """Sums each dispatcher's compile CPU time, excluding nested compiles (numba compiles callees inside)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = collections.defaultdict(float)
        self._stack: list[list[float]] = []

    def on_start(self, ev: event.Event) -> None:
        self._stack.append([time.process_time(), 0.0])

    def on_end(self, ev: event.Event) -> None:
        start, nested = self._stack.pop()
        total = time.process_time() - start
        func = ev.data["dispatcher"].py_func
        self.seconds[f"{func.__module__}.{func.__qualname__}"] += total - nested
        if self._stack:
            self._stack[-1][1] += total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-d", "--dataset", default="synth-mtwawinda")
    parser.add_argument("estimators", nargs="*", help="default: every registered baseline")
    args = parser.parse_args()

    recorder = ExclusiveCompileTime()
    event.register("numba:compile", recorder)
    from imubench.data.catalog import open_dataset
    from imubench.estimators.recipe import resolve_estimator
    from imubench.estimators.registry import list_estimators
    from imubench.harness.probe import probe

    ds = open_dataset(args.dataset)
    names = args.estimators or [e.name for e in list_estimators() if e.baseline]
    for name in names:
        t0 = time.process_time()
        probe(resolve_estimator(name), ds, "test", stream_check=True, cache=False)
        print(f"probe {name}: {time.process_time() - t0:.1f} core-s")
    total = sum(recorder.seconds.values())
    print(f"\nnumba compile: {total:.1f} core-s over {len(recorder.seconds)} functions")
    for func, seconds in sorted(recorder.seconds.items(), key=lambda kv: -kv[1])[:25]:
        print(f"{seconds:7.2f}  {func}")
    repeated = [d for d in gc.get_objects() if isinstance(d, CPUDispatcher) and len(d.signatures) > 1]
    for d in repeated:
        print(f"compiled {len(d.signatures)}x: {d.py_func.__module__}.{d.py_func.__qualname__}")


if __name__ == "__main__":
    main()
