"""Dependencies: typed aliases over ``app.state`` (settings, store, pool, body parser, metrics) and the tenant
(auth).

All are ``async``: none blocks, and FastAPI runs a plain ``def`` dependency in its thread pool, a thread hop
each (five per request, each adding to the time before the route is entered; CHANGELOG.md).
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Callable
from functools import partial
from typing import Annotated, Any, TypeVar

from fastapi import Depends, Request, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from service.api.body_process import BodyParser
from service.api.metrics import Metrics
from service.core.errors import Unauthorized
from service.runtime.admission import DEFAULT_TENANT, RequestRate
from service.runtime.pool import WorkerPool
from service.settings import Settings
from service.store import Store

T = TypeVar("T")

OPEN_TENANT = DEFAULT_TENANT


async def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


async def get_pool(request: Request) -> WorkerPool:
    pool: WorkerPool = request.app.state.pool
    return pool


async def get_body_parser(request: Request) -> BodyParser:
    parser: BodyParser = request.app.state.body_parser
    return parser


async def get_metrics(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


def key_digest(key: bytes) -> bytes:
    """SHA-256 of a key: what the app keeps and compares (equal lengths, so no length leaks either)."""
    return hashlib.sha256(key).digest()


#: the OpenAPI security scheme of every ``/v1`` operation (and of ``/metrics``); the key is checked by
#: :func:`get_tenant`, this only documents it
BEARER = HTTPBearer(
    scheme_name="apiKey",
    description="an API key of S2H_API_KEYS: `Authorization: Bearer <key>`; not needed when the server runs "
    "in open mode (no keys configured)",
    auto_error=False,
)
BearerDoc = Annotated[HTTPAuthorizationCredentials | None, Security(BEARER)]


async def get_tenant(request: Request, _bearer: BearerDoc = None) -> str:
    """The caller's tenant. Open mode (no ``S2H_API_KEYS``): everyone is ``default``. Each call counts
    against the tenant's requests per minute (:class:`~service.runtime.admission.RequestRate`).

    Keys are compared as SHA-256 digests with :func:`hmac.compare_digest` against every configured key (no
    early exit), and are never logged or echoed.
    """
    tenant = _authenticated(request)
    rate: RequestRate | None = getattr(request.app.state, "request_rate", None)
    if rate is not None:
        rate.hit(tenant)  # S2H_TENANT_REQUESTS_PER_MINUTE: 429 + Retry-After beyond
    return tenant


def _authenticated(request: Request) -> str:
    keys: list[tuple[bytes, str]] = request.app.state.api_keys
    if not keys:
        return OPEN_TENANT
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise Unauthorized()
    return tenant_of_key(keys, token)


def tenant_of_key(keys: list[tuple[bytes, str]], token: str) -> str:
    """The tenant whose key ``token`` is (``keys``: ``app.state.api_keys``), or :class:`Unauthorized`;
    compared as :func:`get_tenant` does."""
    presented = key_digest(token.strip().encode())
    tenant: str | None = None
    for key, owner in keys:
        if hmac.compare_digest(presented, key):
            tenant = owner
    if tenant is None:
        raise Unauthorized("the bearer key is not valid")
    return tenant


async def check_metrics_access(request: Request, _bearer: BearerDoc = None) -> None:
    """``GET /metrics`` with API keys on (counts per route and status are the operator's, not a tenant's):
    the bearer ``S2H_METRICS_KEY`` when it is set, else any tenant's key; open with ``S2H_METRICS_PUBLIC``
    or in open mode. Raises :class:`Unauthorized`."""
    settings: Settings = request.app.state.settings
    if not request.app.state.api_keys or settings.metrics_public:
        return
    expected = settings.metrics_key.get_secret_value()
    if not expected:
        _authenticated(request)
        return
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    presented = key_digest(token.strip().encode()) if scheme.lower() == "bearer" else b""
    if not hmac.compare_digest(presented, key_digest(expected.encode())):
        raise Unauthorized("GET /metrics needs 'Authorization: Bearer <S2H_METRICS_KEY>'")


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
PoolDep = Annotated[WorkerPool, Depends(get_pool)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
BodyParserDep = Annotated[BodyParser, Depends(get_body_parser)]
TenantDep = Annotated[str, Depends(get_tenant)]


async def in_thread(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Run a short blocking call (a store transaction) off the event loop."""
    return await run_in_threadpool(partial(fn, *args, **kwargs))
