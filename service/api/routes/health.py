"""Liveness, readiness and metrics."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.concurrency import run_in_threadpool

from service.api.deps import MetricsDep, check_metrics_access

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="Liveness")
async def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get(
    "/readyz",
    summary="Readiness",
    responses={503: {"description": "not ready: the body names the failing checks"}},
)
async def readyz(request: Request) -> JSONResponse:
    """Ready when the model is loaded, the worker pool is warm and the store is reachable."""
    checks: dict[str, bool] = {}
    for name, check in request.app.state.readiness.items():
        try:
            checks[name] = bool(await run_in_threadpool(check))
        except Exception:
            checks[name] = False
    ready = all(checks.values())
    body: dict[str, object] = {"status": "ready" if ready else "not ready", "checks": checks}
    if getattr(request.app.state, "store", None) is not None and getattr(
        request.app.state.store, "read_only", False
    ):
        body["store"] = "read-only data directory: reads are served, writes answer 503"
    model = getattr(request.app.state, "model_info", None)
    if callable(model):
        body["model"] = model()
    return JSONResponse(body, status_code=200 if ready else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE_LATEST: {"schema": {"type": "string"}}}},
        401: {"description": "API keys are on and the bearer key is missing or not valid for /metrics"},
    },
    dependencies=[Depends(check_metrics_access)],
)
async def metrics(metrics: MetricsDep) -> Response:
    """Requests, latency histograms, frames retargeted, pool queue depth and workers (text exposition).

    With API keys on it needs a bearer key: ``S2H_METRICS_KEY`` when set, else any tenant's key
    (``S2H_METRICS_PUBLIC=true`` opens it)."""
    return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)
