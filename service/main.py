"""App factory: ``create_app(settings)`` builds the FastAPI application; nothing heavy runs at import.

The lifespan opens the store, spawns and warms the worker pool (each worker loads the ASRN once) and starts
the job runner; everything lives on ``app.state`` and is reached through :mod:`service.api.deps`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from functools import partial
from typing import Any

from fastapi import Depends, FastAPI
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool
from starlette.middleware.cors import CORSMiddleware

from service import __version__
from service.api.body import document_request_bodies
from service.api.body_process import BodyParser
from service.api.deps import get_tenant, key_digest
from service.api.errors import install_error_handlers
from service.api.metrics import Metrics
from service.api.middleware import (
    BodyLimitMiddleware,
    HeapTrimMiddleware,
    HttpHygieneMiddleware,
    MetricsMiddleware,
)
from service.api.routes import health, home, jobs, preview, retarget, rigs, stream
from service.app.jobs import run_job
from service.app.stream import OpenStreams
from service.jobs.choice import job_runner_for
from service.jobs.runner import job_concurrency
from service.runtime.admission import RequestRate, TenantLimits
from service.runtime.pool import WorkerPool
from service.settings import Settings
from service.store import open_store
from service.tasks.registry import TASKS, init_worker

log = logging.getLogger("s2h")

DESCRIPTION = """Semantics-preserving hand-animation retargeting (Semantics2Hands: TBS frames, ASM, ASRN).

Quaternions are `[x, y, z, w]`, glTF node-local; lengths are in the rig's units; times in seconds.
Errors are `application/problem+json` (RFC 9457). With `S2H_API_KEYS` set, `/v1` needs
`Authorization: Bearer <key>`.
"""


def _operation_id(route: APIRoute) -> str:
    return f"{route.tags[0]}-{route.name}" if route.tags else route.name


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application. ``settings`` defaults to the environment (``S2H_*``)."""
    settings = settings or Settings()
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        cores = os.cpu_count() or 1
        if settings.workers * settings.intra_op_threads > cores:
            log.warning(
                "S2H_WORKERS x S2H_INTRA_OP_THREADS = %d exceeds the %d CPU cores: expect oversubscription",
                settings.workers * settings.intra_op_threads,
                cores,
            )
        store = await run_in_threadpool(open_store, settings)
        pool = WorkerPool(
            settings.workers,
            queue_size=settings.queue_size,
            tasks=TASKS,
            initializer=init_worker,
            init_args=(str(settings.model), settings.intra_op_threads),
            default_timeout_s=settings.request_timeout_s,
            hooks=metrics.pool_hooks(),
            tenant_limits=TenantLimits(settings.tenant_max_tasks, settings.tenant_max_frames),
            express=settings.express_workers,
            niceness=settings.worker_niceness,
        )
        pool.start()
        parser = BodyParser()
        parser.start()
        app.state.body_parser = parser
        app.state.store = store
        app.state.pool = pool
        metrics.bind_pool(pool)
        runner = job_runner_for(
            store, partial(run_job, store, pool, settings), job_concurrency(pool.size), settings
        )
        app.state.jobs = runner
        readiness: dict[str, Callable[[], bool]] = {
            "store": store.ping,
            "pool": lambda: pool.warm,
            "model": lambda: bool(pool.worker_info.get("model_loaded")),
        }
        app.state.readiness = readiness
        app.state.model_info = lambda: {
            "path": settings.model.name,
            "sha256": pool.worker_info.get("model_sha256"),
            "error": pool.worker_info.get("model_error"),
        }
        if not await run_in_threadpool(pool.wait_ready):
            log.error("the worker pool did not become ready; /readyz reports it")
        elif not pool.worker_info.get("model_loaded"):
            log.warning(
                "ASRN model not loaded (%s): mode 'asrn' answers 503", pool.worker_info.get("model_error")
            )
        await runner.start()
        base = getattr(app.state, "base_url", "")  # set by `s2h serve`
        log.info("s2h %s ready%s", __version__, f" on {base}/" if base else "")
        for path, what in home.LINKS[:4]:
            log.info("  %-36s %s", f"{base}{path}", what)
        try:
            yield
        finally:
            await runner.stop()
            await run_in_threadpool(pool.stop)
            await run_in_threadpool(parser.stop)
            await run_in_threadpool(store.close)

    app = FastAPI(
        title="s2h",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
        docs_url=None,  # served by routes/home.py from vendored files, not from a CDN
        redoc_url=None,
        swagger_ui_oauth2_redirect_url=None,
    )
    app.router.redirect_slashes = False  # "/v1/rigs/" is a 404 naming the path without the slash, not a 307
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.api_keys = [
        (key_digest(key.encode()), tenant) for key, tenant in settings.tenant_keys().items()
    ]
    app.state.request_rate = RequestRate(settings.tenant_requests_per_minute)
    app.state.streams = OpenStreams(settings.stream_max_per_tenant)
    app.state.readiness = {"store": lambda: False, "pool": lambda: False, "model": lambda: False}
    install_error_handlers(app)
    app.include_router(home.router)
    app.include_router(health.router)
    app.include_router(preview.router)
    v1: list[Any] = [Depends(get_tenant)]
    for router in (rigs.router, retarget.router, jobs.router):
        app.include_router(router, dependencies=v1)
    app.include_router(stream.router)  # a WebSocket: its key comes on the upgrade or in its first message
    app.add_middleware(HttpHygieneMiddleware)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_upload_bytes)
    origins = [o.strip() for o in settings.cors_origins.split(",") if o.strip()]
    if origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=origins,
            allow_methods=["GET", "POST", "PATCH", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Accept", "If-None-Match", "If-Match"],
            expose_headers=["ETag", "Location", "Retry-After", "S2H-Warnings", "S2H-Scores"],
        )
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    app.add_middleware(HeapTrimMiddleware)
    document_request_bodies(app)
    return app
