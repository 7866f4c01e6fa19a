"""numba's ``njit``, imported so that a stray ``coverage.py`` cannot break it.

numba extends the ``coverage`` package when it can import it, and fails on import when
``coverage`` is some other module: a ``coverage.py`` in a script's folder, such as
``benchmarks/coverage.py`` for every script run from ``benchmarks/``. Where ``coverage`` is not
the package, numba is imported with ``coverage`` hidden (it then does without it).
"""

from __future__ import annotations

import importlib.util
import sys


def _coverage_is_a_plain_module() -> bool:
    try:
        spec = importlib.util.find_spec("coverage")
    except (ImportError, ValueError):
        return False
    return spec is not None and spec.submodule_search_locations is None


if "numba" not in sys.modules and _coverage_is_a_plain_module():
    _saved = sys.modules.get("coverage")
    sys.modules["coverage"] = None  # type: ignore[assignment]  # `import coverage` raises ImportError
    try:
        from numba import njit
    finally:
        if _saved is None:
            del sys.modules["coverage"]
        else:
            sys.modules["coverage"] = _saved
else:
    from numba import njit

__all__ = ["njit"]
