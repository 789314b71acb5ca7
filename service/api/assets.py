"""Static files the service ships (the preview, Swagger UI), served by bare name from one folder."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

from fastapi.responses import FileResponse

from service.core.errors import NotFound

#: a bare file name: no path separators, no leading dot
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,100}$")


def asset(
    folder: Path, name: str, types: Mapping[str, str], headers: Mapping[str, str], what: str
) -> FileResponse:
    """The file ``name`` of ``folder`` with the media type its suffix has in ``types``, or :class:`NotFound`
    ("no ``what`` asset …") for any other name, suffix or a missing file."""
    path = folder / name
    if not _NAME.match(name) or path.suffix not in types or not path.is_file():
        raise NotFound(f"no {what} asset {name!r}")
    return FileResponse(path, media_type=types[path.suffix], headers=dict(headers))
