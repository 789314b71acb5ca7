"""``POST /v1/retarget``: a synchronous retarget, answered as JSON or as a GLB (``Accept``)."""

from __future__ import annotations

import json

from fastapi import APIRouter, Request, Response

from service.api.body import OPENAPI_BODY, retarget_body
from service.api.deps import BodyParserDep, MetricsDep, PoolDep, SettingsDep, StoreDep, TenantDep
from service.api.negotiation import GLB, choose
from service.api.responses import PROBLEMS, RESULT_CONTENT
from service.api.schemas import RetargetResponse
from service.app import retarget as app_retarget

router = APIRouter(tags=["retarget"])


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
    parser: BodyParserDep,
) -> Response:
    """Retarget the source rig's finger motion onto the target rig.

    ``Accept: application/json`` (default) gives node-local rotations (x, y, z, w) for every mapped finger
    joint of the target plus scores; ``Accept: model/gltf-binary`` gives the target rig with one animation.
    Clips over ``S2H_SYNC_MAX_FRAMES`` frames get 413: POST them to ``/v1/jobs``.
    """
    # a tenant over its share (429) or a full pool (503) is refused before the body is parsed
    with pool.reserve(tenant) as place:
        # the RetargetRequest schema, without pydantic on every float; a large body off the event loop
        body = await retarget_body(request, parser, max_frames=settings.max_frames(sync=True))
        representation = choose(request.headers.get("accept"))
        out = await app_retarget.retarget(
            store,
            pool,
            settings,
            tenant,
            body.request,
            frames=body.frames,
            nodes=body.nodes,
            output=representation,
            reservation=place,
        )
    metrics.frames.labels(body.mode).inc(int(out["frames"]))
    if representation == "glb":
        headers = {"Content-Disposition": 'attachment; filename="retarget.glb"'}
        warnings = out.get("glb_warnings") or []  # the result's warnings, then the GLB writer's repairs
        if warnings:
            headers[WARNINGS_HEADER] = warnings_header(warnings)
        headers[SCORES_HEADER] = json.dumps(out["scores"], separators=(",", ":"))
        return Response(out["glb"], media_type=GLB, headers=headers)
    return Response(out["json"], media_type="application/json")


WARNINGS_HEADER = "S2H-Warnings"
SCORES_HEADER = "S2H-Scores"
"""A GLB answer's scores per target side (``tasks.retarget.SUMMARY_SCORES``), as compact JSON."""


def warnings_header(warnings: list[str], limit: int = 4096) -> str:
    """The GLB's warnings (what was repaired or dropped): a JSON list of ASCII strings, at most ``limit``."""
    text = json.dumps(warnings, ensure_ascii=True)
    while len(text) > limit and warnings:
        warnings = warnings[:-1]
        text = json.dumps([*warnings, "..."], ensure_ascii=True)
    return text
