"""What the benchmarks share: the best of repeated wall-clock timings."""

from __future__ import annotations

import math
import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeats: int = 5) -> float:
    """The shortest of ``repeats`` runs of ``fn`` [s] (the least disturbed by the machine)."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
