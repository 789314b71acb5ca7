"""``POST /v1/retarget``: a synchronous retarget, answered as JSON or as a GLB (``Accept``)."""

from __future__ import annotations

import json
from functools import partial
from typing import Any

from fastapi import APIRouter, Request, Response

from service.api.body import OPENAPI_BODY, RetargetBody, retarget_body
from service.api.deps import MetricsDep, PoolDep, SettingsDep, StoreDep, TenantDep
from service.api.negotiation import GLB, choose
from service.api.schemas import Problem, RetargetResponse
from service.errors import InvalidInput, TooManyFrames
from service.jobs import task_args
from service.settings import Settings, semantic_refinement_on

router = APIRouter(tags=["retarget"])

PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (401, 404, 406, 413, 422, 503, 504)
}

RESULT_CONTENT: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "the retargeted finger rotations (JSON) or the target rig animated with them (GLB)",
        "content": {GLB: {"schema": {"type": "string", "format": "binary"}}},
    }
}


def check_motion_size(body: RetargetBody, settings: Settings, max_frames: int, *, sync: bool) -> None:
    if body.nodes is None or body.frames is None:  # an {"animation": ...} motion: checked by the worker
        return
    if body.nodes > settings.max_nodes_per_motion:
        raise InvalidInput(
            f"the motion animates {body.nodes} nodes; at most {settings.max_nodes_per_motion} are allowed"
        )
    if body.frames > max_frames:
        semantic = semantic_refinement_on(body.request)
        raise TooManyFrames.for_clip(body.frames, max_frames, sync=sync, semantic=semantic)


@router.post(
    "/v1/retarget",
    response_model=RetargetResponse,
    response_model_exclude_none=True,
    responses={**RESULT_CONTENT, **PROBLEMS},
    summary="Retarget a clip (synchronous)",
    openapi_extra=OPENAPI_BODY,
)
async def retarget(
    request: Request,
    tenant: TenantDep,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    metrics: MetricsDep,
) -> Response:
    """Retarget the source rig's finger motion onto the target rig.

    ``Accept: application/json`` (default) gives node-local rotations (x, y, z, w) for every mapped finger
    joint of the target plus scores; ``Accept: model/gltf-binary`` gives the target rig with one animation.
    Clips over ``S2H_SYNC_MAX_FRAMES`` frames (``S2H_SYNC_SEMANTIC_MAX_FRAMES`` with
    ``semantic_refinement``) get 413: POST them to ``/v1/jobs``.
    """
    body = await retarget_body(request)  # the RetargetRequest schema, without pydantic on every float
    representation = choose(request.headers.get("accept"))
    max_frames = settings.max_frames(body.request, sync=True)
    check_motion_size(body, settings, max_frames, sync=True)
    arguments = partial(
        task_args, store, tenant, body.request, outputs=[representation], max_frames=max_frames, sync=True
    )  # the stored rigs are read in the pool's slot thread, right before the task is sent
    out = await pool.run("service.usecases:retarget", timeout_s=settings.request_timeout_s, prepare=arguments)
    metrics.frames.labels(body.mode).inc(int(out["frames"]))
    if representation == "glb":
        headers = {"Content-Disposition": 'attachment; filename="retarget.glb"'}
        warnings = out.get("glb_warnings") or []
        if warnings:
            headers[WARNINGS_HEADER] = warnings_header(warnings)
        return Response(out["glb"], media_type=GLB, headers=headers)
    return Response(out["json"], media_type="application/json")


WARNINGS_HEADER = "S2H-Warnings"


def warnings_header(warnings: list[str], limit: int = 4096) -> str:
    """The GLB's warnings (what was repaired or dropped): a JSON list of ASCII strings, at most ``limit``."""
    text = json.dumps(warnings, ensure_ascii=True)
    while len(text) > limit and warnings:
        warnings = warnings[:-1]
        text = json.dumps([*warnings, "..."], ensure_ascii=True)
    return text
