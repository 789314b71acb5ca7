"""Typed errors raised while reading, checking and writing rig files.

Every error carries an HTTP ``status`` the API maps it to (``application/problem+json``), a short ``title``
and a ``code`` (a stable slug for the problem ``type``). The message (``detail``) names what is wrong in the
upload — an accessor index, an extension name, a limit — and never a file-system path or a stack trace.

::

    RigError (422)
    ├── RigFormatError (400)            malformed, truncated, wrong magic, broken references, NaN/inf, cycles
    │   └── UnsupportedFormatError (415) not a glTF/GLB/VRM/FBX file at all
    ├── ExternalReferenceError (422)    a buffer that is not an embedded ``data:`` URI
    ├── UnsupportedExtensionError (415) a required extension we cannot decode (Draco, meshopt, ...)
    ├── RigLimitError (413)             counts or sizes over the configured limits
    ├── RigConversionError (422)        the FBX converter failed or timed out
    └── HandNotFoundError (422)         the rig has no usable hand (raised by the hand finder)
"""

from __future__ import annotations


class RigError(Exception):
    """Base class: an uploaded rig that cannot be used. ``str(err)`` is the client-facing detail."""

    status: int = 422
    title: str = "Unusable rig"
    code: str = "rig-error"

    def __init__(self, detail: str) -> None:
        super().__init__(detail)
        self.detail = detail


class RigFormatError(RigError):
    """The bytes are not a well-formed glTF/GLB/VRM/FBX file (truncated, wrong magic, dangling indices...)."""

    status = 400
    title = "Malformed rig file"
    code = "rig-format"


_MALFORMED = {
    KeyError: "a required member is missing",
    TypeError: "a member has the wrong JSON type",
    IndexError: "an index points past the end of its array",
    AttributeError: "a member has the wrong JSON type",
    ValueError: "a value is out of range",
    OverflowError: "a value is out of range",
}


def malformed(exc: Exception, what: str = "the glTF structure") -> RigFormatError:
    """The error for a shape the structured checks did not foresee, in words, not an exception type name."""
    reason = next((text for kind, text in _MALFORMED.items() if isinstance(exc, kind)), "it is inconsistent")
    return RigFormatError(f"{what} is malformed: {reason}")


class UnsupportedFormatError(RigFormatError):
    """The upload is none of the accepted formats."""

    status = 415
    title = "Unsupported rig format"
    code = "rig-unsupported-format"


class ExternalReferenceError(RigError):
    """A buffer refers to data outside the upload (http:, file:, a relative path). We never open those."""

    status = 422
    title = "External reference refused"
    code = "rig-external-reference"


class UnsupportedExtensionError(RigError):
    """A required glTF extension that the reader cannot decode; ``extension`` names it."""

    status = 415
    title = "Unsupported glTF extension"
    code = "rig-unsupported-extension"

    def __init__(self, extension: str, detail: str | None = None) -> None:
        super().__init__(
            detail or f"the file requires the glTF extension {extension!r}, which is not supported"
        )
        self.extension = extension


class RigLimitError(RigError):
    """A count or size above the configured limits, or a count that the file's own buffers cannot hold."""

    status = 413
    title = "Rig exceeds limits"
    code = "rig-limit"


class RigConversionError(RigError):
    """The FBX converter rejected the file, crashed or ran out of time."""

    status = 422
    title = "Rig conversion failed"
    code = "rig-conversion"


class HandNotFoundError(RigError):
    """No usable hand in the rig (raised by :mod:`service.rigs.handfind`); detail: what is missing."""

    status = 422
    title = "Hand not found"
    code = "rig-hand-not-found"
