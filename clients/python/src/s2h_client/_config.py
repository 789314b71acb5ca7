"""Small typed value objects for the clients' configuration."""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["DEFAULT_BASE_URL", "DEFAULT_TIMEOUT", "Retry"]

DEFAULT_BASE_URL = "http://127.0.0.1:8000"
DEFAULT_TIMEOUT = 60.0


@dataclass(frozen=True)
class Retry:
    """When and how long to retry. Only idempotent calls are ever retried.

    Idempotent calls are ``GET``, ``DELETE``, ``PUT``, ``POST /v1/rigs`` (rig ids are derived from the
    uploaded bytes, so uploading the same file again answers ``200`` with the same rig instead of creating a
    second one) and ``POST /v1/jobs``, which the clients always send with an ``Idempotency-Key`` (a repeat
    answers the job the first try created). ``POST /v1/retarget`` and ``PATCH`` are never retried.

    A retried call is one that failed with a transport error (connection refused or reset, timeout) or with a
    status in ``statuses``. The wait before retry ``n`` (0-based) is the response's ``Retry-After`` when it
    has one (a ``Retry-After`` over ``max_retry_after`` is not waited for: the error is raised), otherwise
    ``min(max_backoff, backoff * 2**n)``.
    """

    attempts: int = 3
    """retries after the first try (0 = never retry)"""
    backoff: float = 0.5
    max_backoff: float = 8.0
    max_retry_after: float = 60.0
    statuses: frozenset[int] = field(default_factory=lambda: frozenset({502, 503, 504}))

    def __post_init__(self) -> None:
        if self.attempts < 0 or self.backoff < 0 or self.max_backoff < 0 or self.max_retry_after < 0:
            raise ValueError("Retry values must be >= 0")

    @classmethod
    def coerce(cls, value: Retry | int | None) -> Retry:
        """``Retry`` as is, an int as ``Retry(attempts=n)``, ``None`` as no retries."""
        if isinstance(value, Retry):
            return value
        return cls(attempts=int(value or 0))

    def delay(self, attempt: int, retry_after: float | None = None) -> float | None:
        """Seconds to wait before retry ``attempt`` (0-based), or ``None`` to give up."""
        if attempt >= self.attempts:
            return None
        if retry_after is not None:
            return retry_after if retry_after <= self.max_retry_after else None
        return float(min(self.max_backoff, self.backoff * 2**attempt))
