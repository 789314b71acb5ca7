"""OpenAPI descriptions of the retarget answers shared by ``/v1/retarget`` and ``/v1/jobs``."""

from __future__ import annotations

from typing import Any

from service.api.negotiation import GLB
from service.api.schemas import Problem

PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {"model": Problem, "content": {"application/problem+json": {}}}
    for code in (400, 401, 404, 406, 413, 415, 422, 429, 503, 504)
}

RESULT_CONTENT: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "the retargeted finger rotations (JSON) or the target rig animated with them (GLB)",
        "content": {GLB: {"schema": {"type": "string", "format": "binary"}}},
        "headers": {
            "S2H-Scores": {
                "description": "GLB answers of POST /v1/retarget: per target side, s_palm, s_finger, "
                "s_finger_offdiag, contact_precision, contact_recall and contact_f1, as compact JSON",
                "schema": {"type": "string"},
            },
            "S2H-Warnings": {
                "description": "GLB answers: the JSON answer's warnings, then what the GLB writer "
                "repaired or dropped, a JSON list of strings",
                "schema": {"type": "string"},
            },
        },
    }
}
