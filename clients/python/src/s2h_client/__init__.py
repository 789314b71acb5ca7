"""Python client for the s2h hand-retargeting service: :class:`S2HClient` and :class:`AsyncS2HClient`.

Quaternions are ``(x, y, z, w)``, glTF node-local; errors are the :class:`S2HError` tree built from the
service's problem+json bodies.
"""

from s2h_client._client import AsyncS2HClient, S2HClient
from s2h_client._config import DEFAULT_BASE_URL, Retry
from s2h_client._errors import (
    BadRequest,
    Conflict,
    JobFailed,
    JobTimeout,
    NotFound,
    Overloaded,
    PayloadTooLarge,
    S2HError,
    ServerError,
    Unauthorized,
    Unprocessable,
    Unreachable,
)
from s2h_client._models import (
    Finger,
    FingerOverride,
    FramePolicy,
    Hand,
    Hands,
    Job,
    JobStatus,
    Mat3,
    Mode,
    Motion,
    MotionAnimation,
    MotionTracks,
    Problem,
    Quat,
    RetargetResult,
    Rig,
    RigAnimation,
    Scores,
    Side,
    SkinContact,
    Vec3,
)
from s2h_client._options import RetargetOptions
from s2h_client._version import __version__

__all__ = [
    "DEFAULT_BASE_URL",
    "AsyncS2HClient",
    "BadRequest",
    "Conflict",
    "Finger",
    "FingerOverride",
    "FramePolicy",
    "Hand",
    "Hands",
    "Job",
    "JobFailed",
    "JobStatus",
    "JobTimeout",
    "Mat3",
    "Mode",
    "Motion",
    "MotionAnimation",
    "MotionTracks",
    "NotFound",
    "Overloaded",
    "PayloadTooLarge",
    "Problem",
    "Quat",
    "RetargetOptions",
    "RetargetResult",
    "Retry",
    "Rig",
    "RigAnimation",
    "S2HClient",
    "S2HError",
    "Scores",
    "ServerError",
    "Side",
    "SkinContact",
    "Unauthorized",
    "Unprocessable",
    "Unreachable",
    "Vec3",
    "__version__",
]
