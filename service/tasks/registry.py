"""The registry of worker tasks, by name: what :class:`~service.runtime.pool.WorkerPool` runs.

The pool is built with :data:`TASKS` and :func:`init_worker` (in :func:`service.main.create_app`, the CLI
and the benchmarks); it imports no task itself.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from service.tasks.retarget import retarget
from service.tasks.rigs import override, register
from service.tasks.state import WorkerState
from service.tasks.stream import stream_frame, stream_open


def init_worker(model_path: str, intra_op_threads: int) -> WorkerState:
    return WorkerState(model_path, intra_op_threads)


def ping(state: WorkerState) -> dict[str, Any]:
    return state.info()


TASKS: dict[str, Callable[..., Any]] = {
    "ping": ping,
    "register": register,
    "override": override,
    "retarget": retarget,
    "stream_open": stream_open,
    "stream_frame": stream_frame,
}
