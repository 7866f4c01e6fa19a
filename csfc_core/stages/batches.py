"""Large batches of surface and strip evaluations, split into chunks run on threads.

numpy releases the interpreter lock inside its array operations, so chunks of a
batch evaluated on a few threads use every core. ``CSFC_THREADS`` sets how many
(default: every core, at most 8); a surface that cannot be evaluated from
several threads at once sets ``thread_safe = False`` and callers pass
``threads=False``. Results do not depend on the number of threads: chunks are
independent and concatenated in order.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numpy as np
from numpy.typing import NDArray


def _threads() -> int:
    try:
        wanted = int(os.environ.get("CSFC_THREADS", "0"))
    except ValueError:
        wanted = 0
    return max(1, min(wanted or (os.cpu_count() or 1), 8))


THREADS = _threads()
_pool: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    global _pool
    _pool = None  # a forked child has none of the parent's threads


os.register_at_fork(after_in_child=_forget_pool)


def in_chunks(fn: Callable[..., tuple], n: int, chunk: int, *arrays: NDArray, threads: bool = True) -> tuple:
    """``fn(*arrays)`` over chunks of the leading axis, run on threads; results concatenated.

    ``fn`` must not itself call :func:`in_chunks` (the pool's threads would wait on each other).
    """
    global _pool
    if n <= chunk or THREADS == 1 or not threads:
        return fn(*arrays)
    if _pool is None:
        _pool = ThreadPoolExecutor(THREADS, thread_name_prefix="csfc-batch")
    parts = list(_pool.map(lambda s: fn(*(a[s] for a in arrays)), [slice(i, i + chunk) for i in range(0, n, chunk)]))
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(len(parts[0])))
