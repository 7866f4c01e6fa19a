"""Timing helper shared by the benchmark scripts (run as ``python benchmarks/<name>.py``)."""

from __future__ import annotations

import time
from typing import Callable


def best_time(run: Callable[[], object], repeat: int) -> float:
    """The fastest of ``repeat`` wall-clock runs of ``run()``, in seconds (others share the cores)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)
