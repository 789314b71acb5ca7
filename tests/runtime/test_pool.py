"""The worker pool: bounded queue, crash replacement, timeouts, typed errors across the process boundary."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
from collections.abc import Iterator

import pytest

from service.core.errors import NotFound, Overloaded, TaskTimeout, WorkerCrashed
from service.runtime import shared as shared_args
from service.runtime.pool import TaskError, WorkerPool
from service.runtime.shared import Shared
from tests.api import api_support

pytestmark = pytest.mark.anyio


@pytest.fixture(scope="module")
def pool() -> Iterator[WorkerPool]:
    tasks = {f.__name__: f for f in (api_support.echo, api_support.sleep, api_support.crash)}
    tasks |= {f.__name__: f for f in (api_support.typed_error, api_support.untyped_error)}
    pool = WorkerPool(
        1,
        queue_size=1,
        tasks=tasks,
        initializer=api_support.init_state,
        init_args=("t",),
        default_timeout_s=20,
    )
    pool.start()
    assert pool.wait_ready(120)
    yield pool
    pool.stop()


async def test_runs_tasks_in_another_process(pool: WorkerPool) -> None:
    result = await pool.run("echo", [1, 2])
    assert result["value"] == [1, 2] and result["tag"] == "t" and result["pid"] != os.getpid()
    assert pool.worker_info["tag"] == "t"


async def test_prepare_gives_the_last_argument_in_the_slot_thread(pool: WorkerPool) -> None:
    threads: list[str] = []

    def prepare() -> tuple[list[int]]:
        threads.append(threading.current_thread().name)
        return ([3, 4],)

    assert (await pool.run("echo", prepare=prepare))["value"] == [3, 4]
    assert threads == ["s2h-worker-slot-0"]

    def missing() -> None:
        raise NotFound("source_rig: no rig with id 'x'")

    restarts = pool.restarts
    with pytest.raises(NotFound, match="source_rig"):  # the task fails as prepare failed; the worker stays
        await pool.run("echo", prepare=missing)
    assert pool.restarts == restarts and (await pool.run("echo", 5))["value"] == 5


async def test_shared_arguments_are_sent_once_per_worker(pool: WorkerPool) -> None:
    loads: list[str] = []

    def shared(key: str) -> Shared:
        def load() -> str:
            loads.append(key)
            return f"value of {key}"

        return Shared(("test", key), 100, load)

    for _ in range(3):
        assert (await pool.run("echo", shared("a")))["value"] == "value of a"
    assert loads == ["a"]  # the worker kept it
    for pid in pool.pids():  # a new worker holds nothing
        os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(WorkerCrashed):  # crashed, or run on the replacement already
        await pool.run("echo", 0)
    assert (await pool.run("echo", shared("a")))["value"] == "value of a"
    assert loads == ["a", "a"]


async def test_a_worker_lacking_a_shared_argument_gets_it_again(
    pool: WorkerPool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The slot's LRU made larger than the worker's (which evicts what the slot still counts as held): the
    worker answers missing and the value is sent again."""
    monkeypatch.setattr(shared_args, "SHARED_BYTES", 10 * shared_args.SHARED_BYTES)
    big = shared_args.SHARED_BYTES // 10 // 2 + 1  # two of them overflow the worker's LRU
    loads: list[str] = []

    def shared(key: str) -> Shared:
        def load() -> str:
            loads.append(key)
            return key

        return Shared(("big", key), big, load)

    for key in ("a", "b", "c", "a"):
        assert (await pool.run("echo", shared(key)))["value"] == key
    assert loads == ["a", "b", "c", "a"]  # "a" again: evicted in the worker, still held by the slot


async def test_overload_is_immediate_503(pool: WorkerPool) -> None:
    running = asyncio.ensure_future(pool.run("sleep", 1.0))
    await asyncio.sleep(0.2)
    waiting = asyncio.ensure_future(pool.run("echo", 1))
    await asyncio.sleep(0)  # let it submit
    with pytest.raises(Overloaded) as err:
        await pool.run("echo", 2)
    assert err.value.status == 503 and int(err.value.headers["Retry-After"]) >= 1
    await running
    assert (await waiting)["value"] == 1
    assert (await pool.run("echo", 3))["value"] == 3  # recovered


async def test_typed_and_untyped_errors(pool: WorkerPool) -> None:
    with pytest.raises(TaskError) as err:
        await pool.run("typed_error")
    assert (err.value.status, err.value.title, err.value.detail) == (
        422,
        "Typed failure",
        "it says what is wrong",
    )
    assert err.value.type == "urn:s2h:problem:typed-failure"
    with pytest.raises(TaskError) as err:
        await pool.run("untyped_error")
    assert err.value.status == 500 and "secret" not in err.value.detail


async def test_crash_fails_that_task_and_worker_is_replaced(pool: WorkerPool) -> None:
    restarts = pool.restarts
    with pytest.raises(WorkerCrashed) as err:
        await pool.run("crash")
    assert err.value.status == 503
    assert (await pool.run("echo", "after"))["value"] == "after"
    assert pool.restarts == restarts + 1


async def test_killed_mid_task_and_idle(pool: WorkerPool) -> None:
    (pid,) = pool.pids()
    task = asyncio.ensure_future(pool.run("sleep", 10.0))
    for _ in range(1000):  # killed once the worker has the task, however slow the machine
        if pool.busy:
            break
        await asyncio.sleep(0.01)
    await asyncio.sleep(0.05)  # the task message is in the worker's pipe
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(WorkerCrashed):
        await task
    assert (await pool.run("echo", 1))["pid"] != pid
    (idle_pid,) = pool.pids()
    os.kill(idle_pid, signal.SIGKILL)
    await asyncio.sleep(0.3)
    assert (await pool.run("echo", 2))["pid"] != idle_pid  # replaced before use, no failure


async def test_timeout_kills_the_worker(pool: WorkerPool) -> None:
    (pid,) = pool.pids()
    with pytest.raises(TaskTimeout) as err:
        await pool.run("sleep", 30.0, timeout_s=0.5)
    assert err.value.status == 504
    assert (await pool.run("echo", 1))["pid"] != pid


async def test_an_express_task_runs_while_long_ones_hold_every_worker() -> None:
    tasks = {f.__name__: f for f in (api_support.echo, api_support.sleep)}
    pool = WorkerPool(
        1,
        queue_size=4,
        tasks=tasks,
        initializer=api_support.init_state,
        init_args=("t",),
        express=1,
        niceness=10,
    )
    pool.start()
    try:
        assert pool.wait_ready(120) and len(pool.pids()) == 2
        long = [pool.submit_nowait("sleep", 3.0) for _ in range(2)]
        await asyncio.sleep(0.3)  # the first long task is running, the second waits
        small = await asyncio.wait_for(pool.run("echo", 1, express=True), 2.5)
        assert small["value"] == 1 and not any(f.done() for f in long)
        pids = {small["pid"], *[await asyncio.wrap_future(f) for f in long]}
        assert len(pids) == 2  # the small task ran in the express worker, both long ones in the other
        niceness = {pid: os.getpriority(os.PRIO_PROCESS, pid) for pid in pids}
        assert niceness[small["pid"]] == os.getpriority(os.PRIO_PROCESS, 0) < max(niceness.values())
    finally:
        pool.stop()
