"""A bounded pool of worker processes for every piece of CPU work (registration, retargeting, GLB writing).

Design (one slot per worker)::

    event loop ──submit()──► Admission ────► slot thread k ──Pipe──► worker process k (spawned)
         ▲  asyncio.wrap_future  (a queue    (one per worker)        holds the ONNX session once
         │                        per tenant)
         └──────────── concurrent.futures.Future ◄── result / problem dict / crash / timeout

* Workers are *spawned* (no fork of a threaded server); each runs ``initializer(*args)`` once — for the
  service that loads the ASRN and warms it — and then serves one task at a time. A task is a name in the
  pool's registry (``tasks``, given at construction: the pool imports no task), called as
  ``tasks[name](state, *args)`` where ``state`` is what the initializer returned.
* A task may name a ``prepare`` callable: the slot thread calls it right before sending the task and appends
  the tuple it returns to the arguments (the retarget tasks read the stored rigs there: blocking reads off
  the event loop without a thread hop of their own; what it raises fails the task as is).
* An argument wrapped in :class:`~service.runtime.shared.Shared` (a rig's record or file) is kept by the
  worker, by key, for later tasks (:mod:`service.runtime.shared`).
* Bounded by :class:`~service.runtime.admission.Admission`: at most ``size`` tasks run and ``queue_size``
  wait; one more raises :class:`Overloaded` at once (503 + ``Retry-After``), never unbounded latency. Each
  task has a tenant: the waiting tasks are served one tenant after the other, and while several tenants
  use the pool each runs at most its share of the workers and, once it is full, gets
  :class:`~service.core.errors.QuotaExceeded` (429) over its share of the queue (``admission``).
* ``express`` more workers run only tasks submitted with ``express=True`` (the service: small synchronous
  retargets), so that such a task starts at once even while long clips hold every other worker.
* A worker that dies mid-task (killed, segfault, OOM) fails exactly that task with :class:`WorkerCrashed`
  (503); a task past its timeout has its worker killed and fails with :class:`TaskTimeout` (504). Either way
  the slot spawns a fresh worker before taking the next task.
* A worker leads a process group and names its temporary folders after its pid
  (:mod:`service.core.scratch`): whenever it ends (stopped, crashed, killed for a timeout) the pool kills the
  group (a converter it started, e.g. assimp for an FBX, dies with it) and removes those folders (the upload
  the converter was reading goes with them). Between tasks a worker keeps nothing in the temp dir.
* Errors a task raises never cross the pipe as pickled exceptions: the worker turns anything with integer
  ``status`` + ``title`` into a problem dict (4xx, re-raised in the server as :class:`TaskError`) and
  anything else into a logged 500 with no traceback in the reply.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from service.core.errors import S2HError, TaskTimeout, WorkerCrashed, problem_of
from service.core.lru import BytesLRU
from service.core.scratch import remove_temporary_folders_of
from service.runtime.admission import DEFAULT_TENANT, Admission, TenantLimits
from service.runtime.heap import heap_trimmer
from service.runtime.shared import Sent, held_arguments, with_shared
from service.runtime.shared import wire as wire_args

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


Task = Callable[..., Any]
"""A worker task: ``task(state, *args)``, a module-level function (sent to the workers by reference)."""


@dataclass(frozen=True)
class PoolHooks:
    """Callbacks for metrics, called from the slot threads; a failing hook never breaks the pool."""

    on_task_done: Callable[[str, float], None] | None = None  # (task name, seconds including queueing)
    on_overload: Callable[[], None] | None = None
    on_restart: Callable[[], None] | None = None


def _worker_main(
    conn: Connection,
    tasks: Mapping[str, Task],
    initializer: Task | None,
    init_args: tuple[Any, ...],
    niceness: int = 0,
) -> None:
    """A worker process: init once, then serve ``(task name, args)`` messages until EOF or None.

    The worker leads a process group of its own (what it starts, e.g. the FBX converter, is in it and is
    killed with it) and runs ``niceness`` steps below the server's CPU priority."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server handles Ctrl-C and stops us
    try:
        os.setpgid(0, 0)
    except OSError:  # pragma: no cover - already a group leader
        pass
    if niceness:
        os.nice(niceness)
    try:
        state = initializer(*init_args) if initializer else None
        info: dict[str, Any] = getattr(state, "info", dict)()
        conn.send(("ready", info))
    except BaseException as exc:
        conn.send(("init-failed", problem_of(exc)))
        return
    trim = heap_trimmer()
    shared = held_arguments()
    while True:
        trim()
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        name, sent = message
        args = with_shared(sent, shared)
        if isinstance(args, list):
            conn.send(("missing", args))
            continue
        try:
            result = tasks[name](state, *args)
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


def _kill_group(pid: int | None) -> None:
    """SIGKILL the process group a worker led (the worker, and what it started: the FBX converter)."""
    if pid is None:
        return
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):  # nothing left in it (or it was never a group)
        pass


@dataclass
class _Task:
    future: concurrent.futures.Future[Any]
    name: str
    args: tuple[Any, ...]
    timeout_s: float
    queued_at: float = 0.0
    prepare: Callable[[], tuple[Any, ...]] | None = None


class Reservation:
    """The place of one task of ``tenant``, taken by :meth:`WorkerPool.reserve`: filled by the task (once),
    or given back when its ``with`` block ends without one."""

    def __init__(self, admission: Admission[_Task], tenant: str) -> None:
        self._admission = admission
        self.tenant = tenant
        self._open = True

    def fill(self, task: _Task, cost: int, express: bool = False) -> None:
        if not self._open:
            raise RuntimeError("this reservation was already used")
        self._open = False
        self._admission.submit(task, self.tenant, cost, reserved=True, express=express)

    def release(self) -> None:
        if self._open:
            self._open = False
            self._admission.release(self.tenant)

    def __enter__(self) -> Reservation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@dataclass
class _Worker:
    process: Any  # multiprocessing.context.SpawnProcess
    conn: Connection
    info: dict[str, Any] = field(default_factory=dict)
    shared: BytesLRU[None] = field(default_factory=held_arguments)  # the keys of what it holds


class WorkerPool:
    """``size`` spawned workers behind a queue of at most ``queue_size`` waiting tasks, running the tasks of
    the registry ``tasks`` (name → module-level function), and ``express`` more that run only the tasks
    submitted with ``express=True``. The first ``size`` run ``niceness`` steps below the server's CPU
    priority: the event loop and the express workers, which answer small requests, come first when every
    core is busy."""

    def __init__(
        self,
        size: int,
        *,
        queue_size: int,
        tasks: Mapping[str, Task],
        initializer: Task | None = None,
        init_args: tuple[Any, ...] = (),
        default_timeout_s: float = 120.0,
        hooks: PoolHooks | None = None,
        tenant_limits: TenantLimits | None = None,
        express: int = 0,
        niceness: int = 0,
    ) -> None:
        self.size = size
        self.express = express
        self.niceness = niceness
        self.tasks = dict(tasks)
        self.initializer = initializer
        self.init_args = init_args
        self.default_timeout_s = default_timeout_s
        self.hooks = hooks or PoolHooks()
        self.admission: Admission[_Task] = Admission(
            size, queue_size, self.hooks.on_overload, limits=tenant_limits
        )
        self._workers: list[_Worker | None] = [None] * (size + express)  # the express ones last
        self._threads: list[threading.Thread] = []
        self._ready = [threading.Event() for _ in range(size + express)]
        self._stopping = threading.Event()
        self.restarts = 0
        self.worker_info: dict[str, Any] = {}
        self.init_error: dict[str, Any] | None = None

    # -- lifecycle --------------------------------------------------------------------------------------
    def start(self) -> None:
        """Start every slot (non-blocking); :meth:`wait_ready` waits for the workers' first ``ready``."""
        for k in range(self.size + self.express):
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
        left = self.admission.close()  # the slots' take() returns None
        for task in left:  # fail whatever is still queued
            if task.future.set_running_or_notify_cancel():
                task.future.set_exception(WorkerCrashed("the service is shutting down"))
        for thread in self._threads:
            thread.join(timeout_s)
        for k, worker in enumerate(self._workers):
            if worker is not None:
                self._kill(worker)
                self._workers[k] = None

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers if w is not None and w.process.pid is not None]

    # -- submission -------------------------------------------------------------------------------------
    @property
    def queue_depth(self) -> int:
        """Tasks accepted but not yet running."""
        return self.admission.waiting

    @property
    def busy(self) -> int:
        return self.admission.running

    @property
    def completed(self) -> int:
        return self.admission.completed

    def retry_after_s(self) -> int:
        return self.admission.retry_after_s()

    def ensure_capacity(self, tenant: str = DEFAULT_TENANT) -> None:
        """Raise :class:`Overloaded` now if a task of ``tenant`` would be refused (lets routes refuse before
        doing work)."""
        self.admission.check(tenant)

    def reserve(self, tenant: str = DEFAULT_TENANT) -> Reservation:
        """Take the place of one task of ``tenant`` now, or raise :class:`Overloaded` (a route reserves
        before it parses a request body: a refused request costs no parse, and concurrent requests cannot
        all pass a check for the one free place). Use as a context manager; pass it to :meth:`run`."""
        self.admission.reserve(tenant)
        return Reservation(self.admission, tenant)

    def submit_nowait(
        self,
        name: str,
        *args: Any,
        timeout_s: float | None = None,
        prepare: Callable[[], tuple[Any, ...]] | None = None,
        tenant: str = DEFAULT_TENANT,
        cost: int = 0,
        reservation: Reservation | None = None,
        express: bool = False,
    ) -> concurrent.futures.Future[Any]:
        """Queue the task ``name`` of ``tenant`` (worth ``cost`` frames) or raise :class:`Overloaded`;
        returns a concurrent future. ``prepare()`` (called in the slot thread just before the task is sent)
        gives the last arguments. With ``reservation`` (of :meth:`reserve`) the task takes its place.
        ``express``: an express worker may run it (a small task that should not wait for long ones)."""
        if self._stopping.is_set():
            raise WorkerCrashed("the service is shutting down")
        if name not in self.tasks:
            raise KeyError(f"no task {name!r} in this pool (tasks: {', '.join(sorted(self.tasks))})")
        future: concurrent.futures.Future[Any] = concurrent.futures.Future()
        timeout = timeout_s or self.default_timeout_s
        task = _Task(future, name, args, timeout, time.monotonic(), prepare)
        if reservation is not None:
            reservation.fill(task, cost, express)
        else:
            self.admission.submit(task, tenant, cost, express=express)
        return future

    async def run(
        self,
        name: str,
        *args: Any,
        timeout_s: float | None = None,
        prepare: Callable[[], tuple[Any, ...]] | None = None,
        tenant: str = DEFAULT_TENANT,
        cost: int = 0,
        reservation: Reservation | None = None,
        express: bool = False,
    ) -> Any:
        """Run ``tasks[name](state, *args, *prepare())`` in a worker for ``tenant`` and await its result
        (raises the task's error, or what ``prepare`` raised)."""
        future = self.submit_nowait(
            name,
            *args,
            timeout_s=timeout_s,
            prepare=prepare,
            tenant=tenant,
            cost=cost,
            reservation=reservation,
            express=express,
        )
        return await asyncio.wrap_future(future)

    # -- slots ------------------------------------------------------------------------------------------
    def _spawn(self, k: int) -> _Worker | None:
        parent, child = _CTX.Pipe(duplex=True)
        process = _CTX.Process(
            target=_worker_main,
            args=(
                child,
                self.tasks,
                self.initializer,
                self.init_args,
                0 if k >= self.size else self.niceness,
            ),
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
        _kill_group(worker.process.pid)  # whatever it started and left running
        remove_temporary_folders_of(worker.process.pid)  # whatever its killed work left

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
            taken = self.admission.take(express_only=k >= self.size)
            if taken is None:
                return
            task, tenant, cost = taken
            if not task.future.set_running_or_notify_cancel():
                self.admission.finish(tenant, cost, None)
                continue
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
                self.admission.finish(tenant, cost, None)
                continue
            started = time.monotonic()
            try:
                self._execute(k, task)
            finally:
                self.admission.finish(tenant, cost, time.monotonic() - started)
                if self.hooks.on_task_done is not None:
                    try:
                        self.hooks.on_task_done(task.name, time.monotonic() - task.queued_at)
                    except Exception:  # a metrics hook never breaks the pool
                        log.exception("on_task_done hook failed")

    def _execute(self, k: int, task: _Task) -> None:
        worker = self._workers[k]
        assert worker is not None
        error: BaseException
        try:
            args = task.args if task.prepare is None else (*task.args, *task.prepare())
            wire = wire_args(args, lambda key: key in worker.shared)
        except Exception as exc:  # the task's own failure (e.g. a rig not found): the worker is fine
            task.future.set_exception(exc)
            return
        deadline = time.monotonic() + task.timeout_s
        try:
            kind, payload = self._exchange(worker, (task.name, wire), deadline)
            if kind == "missing":  # the worker lacks what its slot thought it held
                log.warning("worker %d lacked %d shared argument(s); sending them", k, len(payload))
                lacking = set(payload)
                wire = wire_args(args, lambda key: key in worker.shared and key not in lacking)
                kind, payload = self._exchange(worker, (task.name, wire), deadline)
            if kind in ("ok", "error"):
                for a in wire:  # as the worker touched them
                    if isinstance(a, Sent):
                        worker.shared.put(a.key, None, a.size)
                if kind == "ok":
                    task.future.set_result(payload)
                else:
                    task.future.set_exception(TaskError(payload))
                return
            if kind == "timeout":
                log.warning("task %s ran past %.1f s; replacing worker %d", task.name, task.timeout_s, k)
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
            _kill_group(worker.process.pid)  # busy or broken: no polite shutdown, its children too
            worker.process.kill()
        self._kill(worker)
        self._workers[k] = None
        self.restarts += 1
        if self.hooks.on_restart is not None:
            try:
                self.hooks.on_restart()
            except Exception:  # a metrics hook never breaks the pool
                log.exception("on_restart hook failed")
