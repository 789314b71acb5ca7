"""App factory: ``create_app(settings)`` builds the FastAPI application; nothing heavy runs at import."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI

from service import __version__
from service.api.routes import health
from service.settings import Settings


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application. ``settings`` defaults to the environment (``S2H_*``)."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        yield

    app = FastAPI(title="s2h", version=__version__, lifespan=lifespan)
    app.state.settings = settings
    readiness: dict[str, Callable[[], bool]] = {"data_dir": lambda: settings.data_dir.is_dir()}
    app.state.readiness = readiness
    app.include_router(health.router)
    return app
