"""Admission control for the worker pool, fair across tenants.

The pool holds at most ``size + queue_size`` tasks (running + waiting); one more is refused at once, never
queued into unbounded latency. Each task belongs to a tenant, and the tenants share the pool:

* **Alone, a tenant may use the whole machine**: every worker, the whole queue; beyond it
  :class:`~service.core.errors.Overloaded` (503 + ``Retry-After``), exactly as without tenants.
* **While another tenant is active** (a task of its own in the pool, or one admitted in the last
  :data:`ACTIVE_S` seconds), a tenant runs at most its share of the workers (``ceil(size / active)``,
  at least one), so that the others' next task finds a worker free instead of waiting behind a flood; and
  once the pool is full, a tenant under its share of ``size + queue_size`` is still admitted (at most
  twice the capacity in all), while one at or over it gets
  :class:`~service.core.errors.QuotaExceeded` (429 + ``Retry-After``, ``quota: "share"``).
* Waiting tasks are served one tenant after the other (round robin), each tenant's in order.
* **Express** tasks (small synchronous ones, marked so by the caller) may also be taken by the pool's
  express workers (``take(express_only=True)``), which take nothing else and are outside the shares: a
  small request never waits for long clips to finish, whoever sent them.
* :class:`TenantLimits` adds fixed per-tenant caps (settings ``S2H_TENANT_*``; 0 = none, the defaults):
  tasks running or waiting, and frames of those tasks; over either: 429 naming the quota.

``Retry-After`` is the mean task time (exponentially weighted) times the tasks ahead, spread over the
workers the caller may use, clamped to [1, 60] s.

:class:`RequestRate` is the per-tenant requests-per-minute limit (a token bucket), checked by the API.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from service.core.errors import Overloaded, QuotaExceeded

#: weight of the newest task in the running mean of task times
_MEAN_WEIGHT = 0.2
#: a tenant that had a task admitted this recently still counts as active (its next request is expected)
ACTIVE_S = 2.0
#: the tenant of tasks submitted without one (a single-tenant install, internal tasks)
DEFAULT_TENANT = "default"

T = TypeVar("T")


@dataclass(frozen=True)
class TenantLimits:
    """Fixed caps per tenant, whatever the others do; 0 = no cap."""

    max_tasks: int = 0
    """tasks of one tenant running or waiting"""
    max_frames: int = 0
    """frames of one tenant's running and waiting tasks (a task alone may be longer)"""


@dataclass
class _Tenant(Generic[T]):
    waiting: deque[tuple[T, int, bool]] = field(default_factory=deque)  # (item, cost, express)
    running: int = 0
    reserved: int = 0  # places taken by :meth:`Admission.reserve`, not submitted yet
    frames: int = 0
    last_admitted: float = -math.inf

    @property
    def outstanding(self) -> int:
        return self.running + len(self.waiting) + self.reserved


class Admission(Generic[T]):
    """The pool's tasks (items of type ``T``) per tenant: admitted, waiting, running; thread-safe.

    :meth:`submit` admits a task or raises; :meth:`take` (the pool's slot threads) blocks for the next task
    a worker may run; :meth:`finish` counts it done. :meth:`reserve` takes a task's place before the task
    exists (a route about to parse a request body): :meth:`submit` with ``reserved=True`` then fills it, or
    :meth:`release` gives it back.
    """

    def __init__(
        self,
        size: int,
        queue_size: int,
        on_overload: Callable[[], None] | None = None,
        *,
        limits: TenantLimits | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.size = size
        self.queue_size = queue_size
        self.on_overload = on_overload
        self.limits = limits or TenantLimits()
        self.completed = 0
        self._clock = clock
        self._cond = threading.Condition()
        self._tenants: dict[str, _Tenant[T]] = {}
        self._turns: deque[str] = deque()  # tenants with waiting tasks, in serving order
        self._outstanding = 0
        self._running = 0
        self._mean_task_s = 1.0
        self._closed = False

    # -- counters -------------------------------------------------------------------------------------------
    @property
    def capacity(self) -> int:
        return self.size + self.queue_size

    @property
    def waiting(self) -> int:
        with self._cond:
            return max(0, self._outstanding - self._running)

    @property
    def running(self) -> int:
        with self._cond:
            return self._running

    def tenant_outstanding(self, tenant: str) -> int:
        with self._cond:
            entry = self._tenants.get(tenant)
            return entry.outstanding if entry else 0

    def retry_after_s(self) -> int:
        with self._cond:
            ahead = max(1, self._outstanding - self._running + 1)
            return self._retry_after(ahead, self.size)

    def _retry_after(self, ahead: int, workers: int) -> int:
        return max(1, min(60, math.ceil(self._mean_task_s * ahead / max(1, workers))))

    # -- shares ---------------------------------------------------------------------------------------------
    def _active_others(self, tenant: str, now: float) -> int:
        return sum(
            1
            for name, e in self._tenants.items()
            if name != tenant and (e.outstanding > 0 or now - e.last_admitted < ACTIVE_S)
        )

    def _worker_share(self, tenant: str, now: float) -> int:
        """How many workers ``tenant`` may occupy now."""
        others = self._active_others(tenant, now)
        return self.size if others == 0 else max(1, math.ceil(self.size / (others + 1)))

    def _refusal(self, tenant: str, cost: int, now: float) -> Overloaded | None:
        """Why a task of ``tenant`` costing ``cost`` frames would be refused now (``None``: admitted)."""
        entry = self._tenants.get(tenant)
        mine = entry.outstanding if entry else 0
        limits = self.limits
        if limits.max_tasks and mine >= limits.max_tasks:
            return QuotaExceeded(
                f"this tenant already has {mine} tasks running or waiting; at most {limits.max_tasks} "
                "are allowed (S2H_TENANT_MAX_TASKS)",
                quota="tasks",
                limit=limits.max_tasks,
                retry_after=self._retry_after(mine - limits.max_tasks + 1, self._worker_share(tenant, now)),
            )
        frames_error = self._frames_refusal(tenant, cost, now)
        if frames_error is not None:
            return frames_error
        if self._outstanding < self.capacity:
            return None
        others = self._active_others(tenant, now)
        if others == 0 or self._outstanding >= 2 * self.capacity:
            return Overloaded(retry_after=self._retry_after(self._outstanding - self._running + 1, self.size))
        share = max(1, math.ceil(self.capacity / (others + 1)))
        if mine < share:
            return None
        return QuotaExceeded(
            f"the pool is full and this tenant holds {mine} of its tasks, its share while "
            f"{others} other tenant(s) use it is {share}",
            quota="share",
            limit=share,
            retry_after=self._retry_after(mine - share + 1, self._worker_share(tenant, now)),
        )

    def _frames_refusal(self, tenant: str, cost: int, now: float) -> Overloaded | None:
        entry = self._tenants.get(tenant)
        mine, frames = (entry.outstanding, entry.frames) if entry else (0, 0)
        limit = self.limits.max_frames
        if not limit or not mine or frames + cost <= limit:
            return None
        return QuotaExceeded(
            f"this tenant's running and waiting tasks hold {frames} frames; {cost} more would pass the "
            f"limit of {limit} (S2H_TENANT_MAX_FRAMES)",
            quota="frames",
            limit=limit,
            retry_after=self._retry_after(mine, self._worker_share(tenant, now)),
        )

    def _refuse(self, error: Overloaded) -> Overloaded:
        if self.on_overload is not None and not isinstance(error, QuotaExceeded):
            self.on_overload()
        return error

    # -- the pool's side -----------------------------------------------------------------------------------
    def check(self, tenant: str = DEFAULT_TENANT, cost: int = 0) -> None:
        """Raise what :meth:`submit` would raise now, reserving nothing."""
        with self._cond:
            error = self._refusal(tenant, cost, self._clock())
        if error is not None:
            raise self._refuse(error)

    def reserve(self, tenant: str = DEFAULT_TENANT) -> None:
        """Take the place of one task of ``tenant`` now (counted as waiting), or raise what :meth:`submit`
        would raise."""
        with self._cond:
            now = self._clock()
            error = self._refusal(tenant, 0, now)
            if error is None:
                entry = self._tenants.setdefault(tenant, _Tenant())
                entry.reserved += 1
                entry.last_admitted = now
                self._outstanding += 1
        if error is not None:
            raise self._refuse(error)

    def release(self, tenant: str = DEFAULT_TENANT) -> None:
        """Give back a place taken by :meth:`reserve` and not submitted."""
        with self._cond:
            self._tenants[tenant].reserved -= 1
            self._outstanding -= 1
            self._cond.notify_all()

    def submit(
        self,
        item: T,
        tenant: str = DEFAULT_TENANT,
        cost: int = 0,
        *,
        reserved: bool = False,
        express: bool = False,
    ) -> None:
        """Admit ``item`` (a task of ``tenant`` worth ``cost`` frames) to wait for a worker, or raise
        :class:`Overloaded` (503) / :class:`QuotaExceeded` (429). ``reserved``: into the place a
        :meth:`reserve` took (only the frame quota is checked; a refusal gives the place back).
        ``express``: an express worker may take it too."""
        with self._cond:
            now = self._clock()
            if reserved:
                self._tenants[tenant].reserved -= 1
                self._outstanding -= 1
                error = self._frames_refusal(tenant, cost, now)
            else:
                error = self._refusal(tenant, cost, now)
            if error is None:
                entry = self._tenants.setdefault(tenant, _Tenant())
                if not entry.waiting:
                    self._turns.append(tenant)
                entry.waiting.append((item, cost, express))
                entry.frames += cost
                entry.last_admitted = now
                self._outstanding += 1
                self._cond.notify_all()
        if error is not None:
            raise self._refuse(error)

    def take(self, express_only: bool = False) -> tuple[T, str, int] | None:
        """The next task a worker may run, as ``(item, tenant, cost)``, counted running; blocks until there is
        one. ``express_only``: the next express task (an express worker; no share applies). ``None`` once
        :meth:`close` was called."""
        with self._cond:
            while not self._closed:
                now = self._clock()
                wake_at = math.inf
                for _ in range(len(self._turns)):
                    tenant = self._turns[0]
                    entry = self._tenants[tenant]
                    if express_only:
                        index = next((i for i, w in enumerate(entry.waiting) if w[2]), None)
                    else:
                        index = 0 if entry.running < self._worker_share(tenant, now) else None
                    if index is not None:
                        item, cost, _ = entry.waiting[index]
                        del entry.waiting[index]
                        self._turns.popleft()
                        if entry.waiting:
                            self._turns.append(tenant)  # its next task after the others' turn
                        entry.running += 1
                        self._running += 1
                        return item, tenant, cost
                    self._turns.rotate(-1)
                    if not express_only:
                        wake_at = min(wake_at, self._share_grows_at(tenant, now))
                # nothing may run: wait for a submission, a finish, or another tenant going idle
                self._cond.wait(None if wake_at == math.inf else max(0.001, wake_at - now))
            return None

    def _share_grows_at(self, tenant: str, now: float) -> float:
        """When another tenant stops counting as active by recency alone (``tenant``'s share may grow)."""
        times = [
            e.last_admitted + ACTIVE_S
            for name, e in self._tenants.items()
            if name != tenant and e.outstanding == 0 and now - e.last_admitted < ACTIVE_S
        ]
        return min(times, default=math.inf)

    def finish(self, tenant: str, cost: int, ran_s: float | None) -> None:
        """A task taken by :meth:`take` is done after running ``ran_s`` seconds (``None``: it did not run)."""
        with self._cond:
            entry = self._tenants[tenant]
            entry.running -= 1
            entry.frames -= cost
            self._outstanding -= 1
            self._running -= 1
            if ran_s is not None:
                self.completed += 1
                self._mean_task_s = (1 - _MEAN_WEIGHT) * self._mean_task_s + _MEAN_WEIGHT * ran_s
            self._forget_idle(self._clock())
            self._cond.notify_all()

    def _forget_idle(self, now: float) -> None:
        for name in [n for n, e in self._tenants.items() if not e.outstanding and now - e.last_admitted > 60]:
            del self._tenants[name]

    def close(self) -> list[T]:
        """Stop serving: :meth:`take` returns ``None`` from now on; the tasks still waiting are returned
        (counted done)."""
        with self._cond:
            self._closed = True
            left = [w[0] for e in self._tenants.values() for w in e.waiting]
            for entry in self._tenants.values():
                self._outstanding -= len(entry.waiting)
                entry.frames -= sum(w[1] for w in entry.waiting)
                entry.waiting.clear()
            self._turns.clear()
            self._cond.notify_all()
        return left


class RequestRate:
    """At most ``per_minute`` requests per tenant per minute (a token bucket of that size, refilled evenly);
    0 = no limit. Thread-safe."""

    def __init__(self, per_minute: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.per_minute = per_minute
        self._clock = clock
        self._lock = threading.Lock()
        self._buckets: dict[str, tuple[float, float]] = {}  # tenant -> (tokens, at)

    def hit(self, tenant: str) -> None:
        """Count one request of ``tenant`` or raise :class:`QuotaExceeded` (429 + ``Retry-After``)."""
        if self.per_minute <= 0:
            return
        rate = self.per_minute / 60.0
        with self._lock:
            now = self._clock()
            tokens, at = self._buckets.get(tenant, (float(self.per_minute), now))
            tokens = min(float(self.per_minute), tokens + (now - at) * rate)
            if tokens < 1.0:
                self._buckets[tenant] = (tokens, now)
                wait = math.ceil((1.0 - tokens) / rate)
                raise QuotaExceeded(
                    f"this tenant sent more than {self.per_minute} requests in a minute "
                    "(S2H_TENANT_REQUESTS_PER_MINUTE)",
                    quota="requests-per-minute",
                    limit=self.per_minute,
                    retry_after=max(1, min(60, wait)),
                )
            self._buckets[tenant] = (tokens - 1.0, now)
            if len(self._buckets) > 10_000:  # full buckets carry no state: drop them
                full = [t for t, (n, a) in self._buckets.items() if n + (now - a) * rate >= self.per_minute]
                for t in full:
                    del self._buckets[t]
