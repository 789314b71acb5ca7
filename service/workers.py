"""A bounded pool of worker processes for every piece of CPU work (registration, retargeting, GLB writing).

Design (one slot per worker)::

    event loop ──submit()──► queue.Queue ──► slot thread k ──Pipe──► worker process k (spawned)
         ▲  asyncio.wrap_future          (one per worker)            holds the ONNX session once
         └──────────── concurrent.futures.Future ◄── result / problem dict / crash / timeout

* Workers are *spawned* (no fork of a threaded server); each runs ``initializer(*args)`` once — for the
  service that loads the ASRN and warms it — and then serves one task at a time. A task is a dotted name
  ``"package.module:function"`` called as ``function(state, *args)`` where ``state`` is what the initializer
  returned.
* A task may name a ``prepare`` callable: the slot thread calls it right before sending the task and appends
  the tuple it returns to the arguments (the retarget tasks read the stored rigs there: blocking reads off
  the event loop without a thread hop of their own; what it raises fails the task as is).
* An argument wrapped in :class:`Shared` (a rig's record or file) is kept by the worker, by key, for later
  tasks: the slot sends its value only while its worker does not hold it (slot and worker keep the same
  LRU of keys, touched in the same order; a worker that lacks one anyway answers ``missing`` and gets the
  values again).
* Bounded: at most ``size`` tasks run and ``queue_size`` wait; one more raises :class:`Overloaded` at once
  (503 + ``Retry-After``), never unbounded latency.
* A worker that dies mid-task (killed, segfault, OOM) fails exactly that task with :class:`WorkerCrashed`
  (503); a task past its timeout has its worker killed and fails with :class:`TaskTimeout` (504). Either way
  the slot spawns a fresh worker before taking the next task.
* Errors a task raises never cross the pipe as pickled exceptions: the worker turns anything with integer
  ``status`` + ``title`` into a problem dict (4xx, re-raised in the server as :class:`TaskError`) and
  anything else into a logged 500 with no traceback in the reply.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import importlib
import logging
import math
import multiprocessing
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from service.errors import Overloaded, S2HError, TaskTimeout, WorkerCrashed
from service.heap import heap_trimmer
from service.lru import BytesLRU

log = logging.getLogger("s2h.workers")

_CTX = multiprocessing.get_context("spawn")
_START_TIMEOUT_S = 120.0


class TaskError(S2HError):
    """A typed error raised inside a worker, carried back as a problem dict."""

    def __init__(self, problem: dict[str, Any]) -> None:
        self.status = int(problem.get("status", 500))
        self.title = str(problem.get("title", "Error"))
        self.slug = str(problem.get("type", "error")).rsplit(":", 1)[-1]
        extensions = {k: v for k, v in problem.items() if k not in ("type", "title", "status", "detail")}
        super().__init__(str(problem.get("detail", self.title)), **extensions)


def _resolve(dotted: str) -> Callable[..., Any]:
    module, _, name = dotted.partition(":")
    fn = getattr(importlib.import_module(module), name)
    if not callable(fn):
        raise TypeError(f"{dotted} is not callable")
    return fn  # type: ignore[no-any-return]


def problem_of(exc: BaseException) -> dict[str, Any]:
    """The problem dict a worker sends back for ``exc`` (typed 4xx/5xx as is; anything else a bare 500)."""
    from service.errors import problem_from_exception

    rendered = problem_from_exception(exc)
    if rendered is not None:
        return rendered[0]
    traceback.print_exception(exc, file=sys.stderr)
    return {
        "type": "urn:s2h:problem:internal",
        "title": "Internal error",
        "status": 500,
        "detail": "the worker failed to handle this request; the incident has been logged",
    }


#: the bytes of shared arguments a worker keeps (:class:`Shared`; least recently used out first)
SHARED_BYTES = 32 * 2**20


@dataclass(frozen=True)
class Shared:
    """A task argument its worker keeps, by ``key``, for later tasks; the task function gets its value.
    ``load()`` gives the value (called in the slot thread, only when its worker does not hold it; what it
    raises fails the task). ``size``: about its bytes, counted against :data:`SHARED_BYTES`."""

    key: Hashable
    size: int
    load: Callable[[], Any]


@dataclass(frozen=True)
class _Sent:
    """A :class:`Shared` argument as it crosses the pipe: with its value, or ``held`` (the worker has it)."""

    key: Hashable
    size: int
    value: Any
    held: bool


def _with_shared(args: tuple[Any, ...], held: BytesLRU[Any]) -> tuple[Any, ...] | list[Hashable]:
    """``args`` with every :class:`_Sent` replaced by its value (kept in ``held``, most recent last), or the
    keys of those sent ``held`` that the worker does not have."""
    missing = [a.key for a in args if isinstance(a, _Sent) and a.held and a.key not in held]
    if missing:
        return missing
    out = []
    for a in args:
        if isinstance(a, _Sent):
            value = held.get(a.key) if a.held else a.value
            held.put(a.key, value, a.size)
            a = value
        out.append(a)
    return tuple(out)


def _held_arguments() -> BytesLRU[Any]:
    """The shared arguments a worker holds (:data:`SHARED_BYTES` in all); its slot keeps the same LRU of keys
    without the values, touched in the same order, so that it knows what the worker holds."""
    return BytesLRU(lambda: SHARED_BYTES)


def _wire(args: tuple[Any, ...], holds: Callable[[Hashable], bool]) -> tuple[Any, ...]:
    """``args`` as sent: each :class:`Shared` without its value where ``holds(key)``, else loaded."""
    return tuple(
        (_Sent(a.key, a.size, None, True) if holds(a.key) else _Sent(a.key, a.size, a.load(), False))
        if isinstance(a, Shared)
        else a
        for a in args
    )


def _worker_main(conn: Connection, initializer: str | None, init_args: tuple[Any, ...]) -> None:
    """Entry point of a worker process: init once, then serve ``(task, args)`` messages until EOF/None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server handles Ctrl-C and stops us
    try:
        state = _resolve(initializer)(*init_args) if initializer else None
        info: dict[str, Any] = getattr(state, "info", dict)()
        conn.send(("ready", info))
    except BaseException as exc:
        conn.send(("init-failed", problem_of(exc)))
        return
    trim = heap_trimmer()
    shared = _held_arguments()
    while True:
        trim()
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        dotted, sent = message
        args = _with_shared(sent, shared)
        if isinstance(args, list):
            conn.send(("missing", args))
            continue
        try:
            result = _resolve(dotted)(state, *args)
        except BaseException as exc:
            try:
                conn.send(("error", problem_of(exc)))
            except (OSError, ValueError):
                return
            continue
        try:
            conn.send(("ok", result))
        except (OSError, ValueError) as exc:  # unpicklable or pipe closed
            conn.send(("error", problem_of(exc)))


@dataclass
class _Task:
    future: concurrent.futures.Future[Any]
    dotted: str
    args: tuple[Any, ...]
    timeout_s: float
    queued_at: float = 0.0
    prepare: Callable[[], tuple[Any, ...]] | None = None


@dataclass
class _Worker:
    process: Any  # multiprocessing.context.SpawnProcess
    conn: Connection
    info: dict[str, Any] = field(default_factory=dict)
    shared: BytesLRU[None] = field(default_factory=_held_arguments)  # the keys of what it holds


class WorkerPool:
    """``size`` spawned workers behind a queue of at most ``queue_size`` waiting tasks."""

    def __init__(
        self,
        size: int,
        *,
        queue_size: int,
        initializer: str | None = None,
        init_args: tuple[Any, ...] = (),
        default_timeout_s: float = 120.0,
    ) -> None:
        self.size = size
        self.queue_size = queue_size
        self.initializer = initializer
        self.init_args = init_args
        self.default_timeout_s = default_timeout_s
        self._queue: queue.Queue[_Task | None] = queue.Queue()
        self._lock = threading.Lock()
        self._outstanding = 0  # waiting + running
        self._running = 0
        self._workers: list[_Worker | None] = [None] * size
        self._threads: list[threading.Thread] = []
        self._ready = [threading.Event() for _ in range(size)]
        self._stopping = threading.Event()
        self._avg_task_s = 1.0
        self.restarts = 0
        self.completed = 0
        self.worker_info: dict[str, Any] = {}
        self.init_error: dict[str, Any] | None = None
        self.on_restart: Callable[[], None] | None = None
        #: called from the slot threads as ``on_task_done(task, seconds)`` (seconds include queueing)
        self.on_task_done: Callable[[str, float], None] | None = None
        self.on_overload: Callable[[], None] | None = None

    # -- lifecycle --------------------------------------------------------------------------------------
    def start(self) -> None:
        """Start every slot (non-blocking); :meth:`wait_ready` waits for the workers' first ``ready``."""
        for k in range(self.size):
            thread = threading.Thread(target=self._slot, args=(k,), name=f"s2h-worker-slot-{k}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def wait_ready(self, timeout_s: float = _START_TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        return all(ev.wait(max(0.0, deadline - time.monotonic())) for ev in self._ready)

    @property
    def warm(self) -> bool:
        return all(ev.is_set() for ev in self._ready)

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stopping.set()
        for _ in self._threads:
            self._queue.put(None)
        for thread in self._threads:
            thread.join(timeout_s)
        for k, worker in enumerate(self._workers):
            if worker is not None:
                self._kill(worker)
                self._workers[k] = None
        # fail whatever is still queued
        while True:
            try:
                task = self._queue.get_nowait()
            except queue.Empty:
                break
            if task is not None and task.future.set_running_or_notify_cancel():
                task.future.set_exception(WorkerCrashed("the service is shutting down"))

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers if w is not None and w.process.pid is not None]

    # -- submission -------------------------------------------------------------------------------------
    @property
    def queue_depth(self) -> int:
        """Tasks accepted but not yet running."""
        with self._lock:
            return max(0, self._outstanding - self._running)

    @property
    def busy(self) -> int:
        with self._lock:
            return self._running

    def retry_after_s(self) -> int:
        with self._lock:
            waiting = max(1, self._outstanding - self._running + 1)
        return max(1, min(60, math.ceil(self._avg_task_s * waiting / self.size)))

    def ensure_capacity(self) -> None:
        """Raise :class:`Overloaded` now if a task would be refused (lets routes refuse before doing work)."""
        with self._lock:
            full = self._outstanding >= self.size + self.queue_size
        if full:
            if self.on_overload is not None:
                self.on_overload()
            raise Overloaded(retry_after=self.retry_after_s())

    def submit_nowait(
        self,
        dotted: str,
        *args: Any,
        timeout_s: float | None = None,
        prepare: Callable[[], tuple[Any, ...]] | None = None,
    ) -> concurrent.futures.Future[Any]:
        """Queue a task or raise :class:`Overloaded`; returns a concurrent future. ``prepare()`` (called in
        the slot thread just before the task is sent) gives the last arguments."""
        if self._stopping.is_set():
            raise WorkerCrashed("the service is shutting down")
        with self._lock:
            if self._outstanding >= self.size + self.queue_size:
                full = True
            else:
                full = False
                self._outstanding += 1
        if full:
            if self.on_overload is not None:
                self.on_overload()
            raise Overloaded(retry_after=self.retry_after_s())
        future: concurrent.futures.Future[Any] = concurrent.futures.Future()
        timeout = timeout_s or self.default_timeout_s
        self._queue.put(_Task(future, dotted, args, timeout, time.monotonic(), prepare))
        return future

    async def run(
        self,
        dotted: str,
        *args: Any,
        timeout_s: float | None = None,
        prepare: Callable[[], tuple[Any, ...]] | None = None,
    ) -> Any:
        """Run ``dotted(state, *args, *prepare())`` in a worker and await its result (raises the task's
        error, or what ``prepare`` raised)."""
        return await asyncio.wrap_future(
            self.submit_nowait(dotted, *args, timeout_s=timeout_s, prepare=prepare)
        )

    # -- slots ------------------------------------------------------------------------------------------
    def _spawn(self, k: int) -> _Worker | None:
        parent, child = _CTX.Pipe(duplex=True)
        process = _CTX.Process(
            target=_worker_main,
            args=(child, self.initializer, self.init_args),
            name=f"s2h-worker-{k}",
            daemon=True,
        )
        process.start()
        child.close()
        worker = _Worker(process, parent)
        ready = wait([parent, process.sentinel], timeout=_START_TIMEOUT_S)
        if parent in ready:
            try:
                kind, payload = parent.recv()
            except (EOFError, OSError):
                kind, payload = "died", None
            if kind == "ready":
                worker.info = dict(payload or {})
                self.worker_info = worker.info
                return worker
            if kind == "init-failed":
                self.init_error = payload
                log.error("worker %d failed to initialise: %s", k, (payload or {}).get("detail"))
        self._kill(worker)
        return None

    @staticmethod
    def _kill(worker: _Worker) -> None:
        try:
            if worker.process.is_alive():
                worker.conn.send(None)
                worker.process.join(0.5)
        except (OSError, ValueError):
            pass
        if worker.process.is_alive():
            worker.process.kill()
        worker.process.join(5)
        worker.conn.close()

    def _slot(self, k: int) -> None:
        backoff = 0.5
        while not self._stopping.is_set():
            if self._workers[k] is None:
                worker = self._spawn(k)
                if worker is None:
                    if self._stopping.wait(backoff):
                        return
                    backoff = min(backoff * 2, 10.0)
                    continue
                backoff = 0.5
                self._workers[k] = worker
                self._ready[k].set()
            task = self._queue.get()
            if task is None:
                return
            if not task.future.set_running_or_notify_cancel():
                with self._lock:
                    self._outstanding -= 1
                continue
            with self._lock:
                self._running += 1
            current = self._workers[k]
            if current is not None and not current.process.is_alive():  # died while idle: replace first
                log.warning(
                    "worker %d died while idle (exit code %s); replacing it", k, current.process.exitcode
                )
                self._replace(k, current)
                self._workers[k] = self._spawn(k)
                if self._workers[k] is not None:
                    self._ready[k].set()
            if self._workers[k] is None:
                task.future.set_exception(WorkerCrashed("no worker could be started for this request"))
                with self._lock:
                    self._running -= 1
                    self._outstanding -= 1
                continue
            started = time.monotonic()
            try:
                self._execute(k, task)
            finally:
                elapsed = time.monotonic() - started
                self._avg_task_s = 0.8 * self._avg_task_s + 0.2 * elapsed
                if self.on_task_done is not None:
                    try:
                        self.on_task_done(task.dotted.rpartition(":")[2], time.monotonic() - task.queued_at)
                    except Exception:  # a metrics hook never breaks the pool
                        log.exception("on_task_done hook failed")
                with self._lock:
                    self._running -= 1
                    self._outstanding -= 1
                    self.completed += 1

    def _execute(self, k: int, task: _Task) -> None:
        worker = self._workers[k]
        assert worker is not None
        error: BaseException
        try:
            args = task.args if task.prepare is None else (*task.args, *task.prepare())
            wire = _wire(args, lambda key: key in worker.shared)
        except Exception as exc:  # the task's own failure (e.g. a rig not found): the worker is fine
            task.future.set_exception(exc)
            return
        deadline = time.monotonic() + task.timeout_s
        try:
            kind, payload = self._exchange(worker, (task.dotted, wire), deadline)
            if kind == "missing":  # the worker lacks what its slot thought it held
                log.warning("worker %d lacked %d shared argument(s); sending them", k, len(payload))
                lacking = set(payload)
                wire = _wire(args, lambda key: key in worker.shared and key not in lacking)
                kind, payload = self._exchange(worker, (task.dotted, wire), deadline)
            if kind in ("ok", "error"):
                for a in wire:  # as the worker touched them
                    if isinstance(a, _Sent):
                        worker.shared.put(a.key, None, a.size)
                if kind == "ok":
                    task.future.set_result(payload)
                else:
                    task.future.set_exception(TaskError(payload))
                return
            if kind == "timeout":
                log.warning("task %s ran past %.1f s; replacing worker %d", task.dotted, task.timeout_s, k)
                error = TaskTimeout(f"the task ran longer than {task.timeout_s:g} s")
            else:
                log.warning("worker %d died (exit code %s); replacing it", k, worker.process.exitcode)
                error = WorkerCrashed()
        except (EOFError, OSError, ValueError) as exc:
            log.warning("worker %d pipe failed (%s); replacing it", k, type(exc).__name__)
            error = WorkerCrashed()
        except BaseException as exc:  # unpicklable arguments and the like: the task's fault, not the worker's
            if worker.process.is_alive() and not isinstance(exc, (KeyboardInterrupt, SystemExit)):
                if not task.future.done():
                    task.future.set_exception(exc)
                return
            error = exc
        # replace first, answer second: whoever gets the error sees the pool not warm until a new worker is up
        self._replace(k, worker)
        if not task.future.done():
            task.future.set_exception(error)

    @staticmethod
    def _exchange(worker: _Worker, message: tuple[str, tuple[Any, ...]], deadline: float) -> tuple[str, Any]:
        """Send ``message``; the worker's reply (``ok``, ``error``, ``missing``), or ``timeout`` if it ran
        past ``deadline``, or ``died``."""
        worker.conn.send(message)
        ready = wait([worker.conn, worker.process.sentinel], timeout=max(0.0, deadline - time.monotonic()))
        if not ready:
            return "timeout", None
        if worker.conn not in ready:
            return "died", None
        kind, payload = worker.conn.recv()
        return kind, payload

    def _replace(self, k: int, worker: _Worker) -> None:
        self._ready[k].clear()
        if worker.process.is_alive():
            worker.process.kill()  # busy or broken: no polite shutdown
        self._kill(worker)
        self._workers[k] = None
        self.restarts += 1
        if self.on_restart is not None:
            self.on_restart()
