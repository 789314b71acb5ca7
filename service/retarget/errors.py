"""Errors raised while validating or retargeting a motion (rendered as problem+json by the API)."""

from __future__ import annotations


class RetargetInputError(ValueError):
    """A request's motion or hand mapping cannot be retargeted (HTTP 422).

    ``title`` is a short fixed summary; ``detail`` names exactly what is wrong.
    """

    status = 422
    title = "Invalid retarget request"

    def __init__(self, detail: str, *, title: str | None = None, status: int | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        if title is not None:
            self.title = title
        if status is not None:
            self.status = status
