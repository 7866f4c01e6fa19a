"""Progress of ``csfc compare`` and ``csfc sweep``: a bar on a terminal, one line per finished cell.

The workers (processes of a pool, or this process) send events through a
queue (:class:`Events`): ``("step", key, fraction, message)`` while a cell
runs and ``("done", key, status, seconds)`` when it ends. :class:`CellProgress`
shows them: on a terminal a rich progress bar for the whole matrix and one for
every running cell, with a line printed above the bars as each cell ends;
when the output is piped, only those lines. Nothing here touches the
results, so the files do not depend on it.
"""

from __future__ import annotations

import queue
import re
import time
from typing import Any, Callable

#: Least time between two step events of one cell (seconds): the queue stays cheap.
STEP_INTERVAL_S = 0.25

#: The pipeline's stage label in a progress message: ``path (5/9): ...``.
_STAGE = re.compile(r"\((\d+)/(\d+)\)")


def cell_fraction(done: float, total: float, message: str) -> float:
    """The share of a whole run done: the stage's place in the table plus its own share.

    >>> cell_fraction(0.5, 1.0, "path (5/9): tracks")
    0.5
    """
    share = min(max(done / total, 0.0), 1.0) if total > 0 else 0.0
    stage = _STAGE.search(message or "")
    if stage is None:
        return share
    k, n = int(stage.group(1)), int(stage.group(2))
    return (k - 1 + share) / n


class Events:
    """The worker's side: throttled step events and done events of one cell, into ``sink``
    (a queue shared with the parent, or a callable in the same process); no-ops without one."""

    def __init__(self, sink: Any, key: str):
        self.sink, self.key, self._last = sink, key, 0.0

    def _put(self, event: tuple) -> None:
        if self.sink is None:
            return
        if callable(self.sink):
            self.sink(event)
        else:
            self.sink.put(event)

    def step(self, done: float, total: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self._last >= STEP_INTERVAL_S:
            self._last = now
            self._put(("step", self.key, cell_fraction(done, total, message), message))

    def done(self, status: str, seconds: float) -> None:
        self._put(("done", self.key, status, seconds))


class CellProgress:
    """The parent's side: shows the events of ``total`` cells on ``console`` (None: silent)."""

    def __init__(self, console: Any, total: int, what: str = "cells"):
        self.console, self.total, self.what = console, total, what
        self.finished: set[str] = set()
        self.bar = None
        self.tasks: dict[str, Any] = {}
        if console is not None and getattr(console, "is_terminal", False):
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), console=console, transient=True)
            self.overall = self.bar.add_task(f"{what}", total=total)

    def __enter__(self) -> "CellProgress":
        if self.bar is not None:
            self.bar.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.stop()

    def __call__(self, event: tuple) -> None:
        """Show one event."""
        kind, key = event[0], event[1]
        if kind == "step":
            self._step(key, event[2], event[3])
        elif kind == "done":
            self._done(key, event[2], event[3])

    def _step(self, key: str, fraction: float, message: str) -> None:
        if self.bar is None or key in self.finished:
            return
        text = f"  {key}: {message.split(':')[0]}" if message else f"  {key}"
        if key not in self.tasks:
            self.tasks[key] = self.bar.add_task(text, total=1000)
        self.bar.update(self.tasks[key], completed=int(1000 * fraction), description=text)

    def _done(self, key: str, status: str, seconds: float) -> None:
        if key in self.finished:
            return
        self.finished.add(key)
        verdict = str(status).split(":")[0]
        line = f"[{len(self.finished)}/{self.total}] {key}: {verdict} ({seconds:.0f} s)"
        if self.bar is not None:
            if key in self.tasks:
                self.bar.remove_task(self.tasks.pop(key))
            self.bar.update(self.overall, completed=len(self.finished))
            self.bar.console.print(line, markup=False, highlight=False)
        elif self.console is not None:
            self.console.print(line, markup=False, highlight=False, soft_wrap=True)
            file = getattr(self.console, "file", None)
            if file is not None and hasattr(file, "flush"):
                file.flush()

    def drain(self, events: Any, until: Callable[[], bool]) -> None:
        """Show the events of ``events`` (a queue) until ``until()`` holds, then the rest."""
        while True:
            stop = until()
            try:
                while True:
                    self(events.get(timeout=0.0 if stop else 0.2))
            except queue.Empty:
                pass
            except (EOFError, OSError):  # the manager went away: the results still come
                return
            if stop:
                return
