"""``/v1/jobs``: asynchronous retargets for long clips (202 + Location; poll; fetch the result)."""

from __future__ import annotations

import re
from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Header, Request, Response

from service.api.body import OPENAPI_BODY, retarget_body
from service.api.deps import BodyParserDep, SettingsDep, StoreDep, TenantDep, in_thread
from service.api.negotiation import GLB, choose
from service.api.responses import PROBLEMS, RESULT_CONTENT
from service.api.schemas import Job
from service.api.views import job_view
from service.app.jobs import submit_job
from service.core.errors import Conflict, NotFound
from service.runtime.pool import TaskError

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

_ID = re.compile(r"^[0-9a-f]{32}$")


def _json(body: Any, status: int = 200, headers: dict[str, str] | None = None) -> Response:
    return Response(orjson.dumps(body), status_code=status, media_type="application/json", headers=headers)


async def _job(store: Any, tenant: str, job_id: str) -> Any:
    row = await in_thread(store.get_job, tenant, job_id) if _ID.match(job_id) else None
    if row is None:
        raise NotFound(f"no job with id {job_id!r}")
    return row


@router.post(
    "",
    status_code=202,
    response_model=Job,
    responses=PROBLEMS,
    summary="Start a retarget job",
    openapi_extra=OPENAPI_BODY,
)
async def create_job(
    request: Request,
    tenant: TenantDep,
    store: StoreDep,
    settings: SettingsDep,
    parser: BodyParserDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            max_length=255,
            pattern=r"^[\x21-\x7e]+$",
            description="retries with the same key and body get the same job; a different body → 422",
        ),
    ] = None,
) -> Response:
    """Same body as ``POST /v1/retarget``; clips up to ``S2H_JOB_MAX_FRAMES`` frames.

    With ``Idempotency-Key``, a retried submission (same key, same body, same tenant) answers the job it
    created the first time instead of starting another one, on any replica."""
    # the RetargetRequest schema, without pydantic on every float; a large body off the event loop
    body = await retarget_body(request, parser, max_frames=settings.max_frames(sync=False), sync=False)
    row = await submit_job(
        store,
        settings,
        tenant,
        body.request,
        body.json_request(),
        frames=body.frames,
        nodes=body.nodes,
        idempotency_key=idempotency_key,
        wake=request.app.state.jobs.wake,
    )
    return _json(job_view(row), 202, {"Location": f"/v1/jobs/{row.id}", "Retry-After": "1"})


@router.get(
    "/{job_id}",
    response_model=Job,
    response_model_exclude_none=True,
    responses=PROBLEMS,
    summary="Poll a job",
)
async def read_job(job_id: str, tenant: TenantDep, store: StoreDep) -> Response:
    row = await _job(store, tenant, job_id)
    headers = {"Retry-After": "1"} if row.status in ("queued", "running") else None
    return _json(job_view(row), headers=headers)


@router.get(
    "/{job_id}/result",
    responses={
        **RESULT_CONTENT,
        200: {**RESULT_CONTENT[200], "content": {"application/json": {}, **RESULT_CONTENT[200]["content"]}},
        409: PROBLEMS[404],
        **PROBLEMS,
    },
    response_class=Response,
    summary="Fetch a job's result",
)
async def read_job_result(job_id: str, request: Request, tenant: TenantDep, store: StoreDep) -> Response:
    """A succeeded job's result, as JSON (default) or GLB; 409 while queued or running, or if it failed."""
    representation = choose(request.headers.get("accept"))
    row = await _job(store, tenant, job_id)
    if row.status != "succeeded":
        if row.status == "failed":
            raise Conflict("the job failed; its error is in GET /v1/jobs/{id}", job_status=row.status)
        raise Conflict(f"the job is {row.status}; poll GET /v1/jobs/{job_id}", job_status=row.status)
    data = await in_thread(store.get_job_result, tenant, job_id, representation)
    if data is None:
        if representation == "glb" and row.error is not None:
            raise TaskError(row.error)
        raise NotFound("the job has no result of that kind")
    return Response(data, media_type=GLB if representation == "glb" else "application/json")
