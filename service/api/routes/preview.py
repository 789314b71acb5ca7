"""``GET /preview``: the browser preview (a static page built from ``web/preview``, committed under
``service/static/preview`` so that serving it needs no Node). Not part of the API contract (hidden from the
OpenAPI document); the page itself talks to ``/v1`` like any other client.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse, RedirectResponse, Response

from service.api.assets import asset

STATIC = Path(__file__).resolve().parents[2] / "static" / "preview"
_TYPES = {
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".md": "text/markdown; charset=utf-8",
    ".html": "text/html; charset=utf-8",
}
# The page loads nothing from elsewhere: no CDN at run time. GLTFLoader decodes embedded images to blob: URLs.
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
    "connect-src 'self' blob: data:; worker-src 'self' blob:; object-src 'none'; base-uri 'self'; "
    "frame-ancestors 'none'"
)
HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff", "Cache-Control": "no-cache"}

router = APIRouter(tags=["preview"], include_in_schema=False)


@router.get("/preview")
async def page() -> Response:
    return FileResponse(STATIC / "index.html", media_type=_TYPES[".html"], headers=HEADERS)


@router.get("/preview/")
async def page_slash() -> Response:
    return RedirectResponse("../preview", status_code=308)


@router.get("/preview/assets/{name}")
async def preview_asset(name: str) -> Response:
    return asset(STATIC, name, _TYPES, HEADERS, "preview")
