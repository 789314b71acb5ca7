"""``GET /`` (where to go from here) and ``GET /docs`` (Swagger UI from the vendored files of
``service/static/docs``: nothing is loaded from another host). Hidden from the OpenAPI document.
"""

from __future__ import annotations

import html
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response

from service import __version__
from service.api.assets import asset

STATIC = Path(__file__).resolve().parents[2] / "static" / "docs"
_TYPES = {
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
}
# Swagger UI sets inline styles; its scripts, styles, images and requests stay on this origin.
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; "
    "connect-src 'self'; font-src 'self' data:; object-src 'none'; base-uri 'self'; frame-ancestors 'none'"
)
HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff"}

#: (path, what it is), as ``GET /`` lists them
LINKS = [
    ("/docs", "API docs (Swagger UI)"),
    ("/preview", "browser preview: retarget a fixture pose between two rigs and look at both"),
    ("/openapi.json", "the OpenAPI document"),
    ("/readyz", "readiness (model, worker pool, store)"),
    ("/healthz", "liveness"),
    ("/metrics", "Prometheus metrics"),
    ("/v1/rigs", "the rigs registered (POST a rig file here)"),
]

# Relative URLs: the page works under a path prefix too.
DOCS_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>s2h API</title>
<link rel="stylesheet" href="docs/assets/swagger-ui.css">
<link rel="icon" type="image/png" href="docs/assets/favicon-32x32.png">
</head>
<body>
<div id="swagger-ui"></div>
<script src="docs/assets/swagger-ui-bundle.js"></script>
<script src="docs/assets/init.js"></script>
</body>
</html>
"""

router = APIRouter(tags=["home"], include_in_schema=False)


@router.get("/")
async def home(request: Request) -> Response:
    """JSON links; a small HTML page for a browser (``Accept: text/html``)."""
    if "text/html" in request.headers.get("accept", ""):
        items = "\n".join(
            f'<li><a href="{html.escape(path[1:])}">{html.escape(path)}</a>: {html.escape(what)}</li>'
            for path, what in LINKS
        )
        page = (
            '<!doctype html>\n<html lang="en">\n<head><meta charset="utf-8"><title>s2h</title></head>\n'
            "<body>\n"
            f"<h1>s2h {html.escape(__version__)}</h1>\n"
            "<p>Hand-animation retargeting that keeps what the hand means.</p>\n"
            f"<ul>\n{items}\n</ul>\n</body>\n</html>\n"
        )
        return HTMLResponse(page, headers={"Content-Security-Policy": "default-src 'none'"})
    return JSONResponse(
        {
            "service": "s2h",
            "version": __version__,
            "links": dict(LINKS),
        }
    )


@router.get("/docs")
async def docs() -> Response:
    return HTMLResponse(DOCS_PAGE, headers=HEADERS)


@router.get("/docs/assets/{name}")
async def docs_asset(name: str) -> Response:
    return asset(STATIC, name, _TYPES, {**HEADERS, "Cache-Control": "public, max-age=86400"}, "docs")
