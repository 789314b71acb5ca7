"""Admission control for the worker pool: at most ``size`` tasks run and ``queue_size`` wait.

One more is refused at once with :class:`~service.core.errors.Overloaded` (503 + ``Retry-After``), never
queued into unbounded latency. ``Retry-After`` is the mean task time (exponentially weighted) times the
tasks ahead, spread over the workers, clamped to [1, 60] s.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from service.core.errors import Overloaded

#: weight of the newest task in the running mean of task times
_MEAN_WEIGHT = 0.2


class Admission:
    """Counters of the tasks a pool holds (``outstanding`` = waiting + running), thread-safe."""

    def __init__(self, size: int, queue_size: int, on_overload: Callable[[], None] | None = None) -> None:
        self.size = size
        self.queue_size = queue_size
        self.on_overload = on_overload
        self.completed = 0
        self._lock = threading.Lock()
        self._outstanding = 0
        self._running = 0
        self._mean_task_s = 1.0

    @property
    def waiting(self) -> int:
        with self._lock:
            return max(0, self._outstanding - self._running)

    @property
    def running(self) -> int:
        with self._lock:
            return self._running

    def retry_after_s(self) -> int:
        with self._lock:
            ahead = max(1, self._outstanding - self._running + 1)
        return max(1, min(60, math.ceil(self._mean_task_s * ahead / self.size)))

    def _full(self) -> bool:
        return self._outstanding >= self.size + self.queue_size

    def _refuse(self) -> Overloaded:
        if self.on_overload is not None:
            self.on_overload()
        return Overloaded(retry_after=self.retry_after_s())

    def check(self) -> None:
        """Raise :class:`Overloaded` if a task would be refused now, reserving nothing."""
        with self._lock:
            full = self._full()
        if full:
            raise self._refuse()

    def admit(self) -> None:
        """Count one more task waiting, or raise :class:`Overloaded`."""
        with self._lock:
            full = self._full()
            if not full:
                self._outstanding += 1
        if full:
            raise self._refuse()

    def start(self) -> None:
        """An admitted task leaves the queue for a worker."""
        with self._lock:
            self._running += 1

    def cancel(self) -> None:
        """An admitted task was cancelled before it started."""
        with self._lock:
            self._outstanding -= 1

    def finish(self, ran_s: float | None) -> None:
        """A started task is done after running ``ran_s`` seconds (``None``: no worker could run it)."""
        with self._lock:
            self._outstanding -= 1
            self._running -= 1
            if ran_s is not None:
                self.completed += 1
                self._mean_task_s = (1 - _MEAN_WEIGHT) * self._mean_task_s + _MEAN_WEIGHT * ran_s
