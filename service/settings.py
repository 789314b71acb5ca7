"""Service settings: every knob is an environment variable with the prefix ``S2H_``."""

from __future__ import annotations

from pathlib import Path

from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Typed settings, built once per app in :func:`service.main.create_app` (never at import)."""

    model_config = SettingsConfigDict(env_prefix="S2H_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = 8000
    data_dir: Path = Path("./var")
    workers: int = 1
    max_upload_mb: int = 64
    sync_max_frames: int = 3000
    api_keys: str = ""
    model: Path | None = None
