"""Service settings: every knob is an environment variable with the prefix ``S2H_``."""

from __future__ import annotations

import os
from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.rigs.limits import DEFAULT_LIMITS, ReadLimits

#: The model shipped in the repository (``models/asrn.onnx`` + ``models/manifest.json``).
DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "models" / "asrn.onnx"

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})


def _default_workers() -> int:
    """One worker per two cores, at least one."""
    return max(1, (os.cpu_count() or 2) // 2)


class Settings(BaseSettings):
    """Typed settings, built once per app in :func:`service.main.create_app` (never at import)."""

    model_config = SettingsConfigDict(env_prefix="S2H_", extra="ignore")

    host: str = Field(
        default="127.0.0.1", description="bind address; open mode (no API keys) only binds loopback"
    )
    port: int = Field(default=8000, ge=0, le=65535)
    data_dir: Path = Field(default=Path("./var"), description="SQLite registry and job results live here")
    workers: int = Field(default_factory=_default_workers, ge=1, le=64, description="worker processes")
    intra_op_threads: int = Field(
        default=1, ge=1, le=64, description="onnxruntime intra-op threads per worker"
    )
    express_workers: int = Field(
        default=1,
        ge=0,
        le=16,
        description="worker processes beside S2H_WORKERS that run only synchronous retargets of at most "
        "S2H_EXPRESS_MAX_FRAMES frames: a small request never waits for long clips",
    )
    express_max_frames: int = Field(default=300, ge=1, description="longest clip an express worker takes")
    worker_niceness: int = Field(
        default=10,
        ge=0,
        le=19,
        description="CPU priority steps (nice) of the S2H_WORKERS workers below the server and the express "
        "workers; 0 where other services share the cores and should not come first",
    )
    queue_size: int = Field(default=8, ge=0, le=10_000, description="tasks waiting for a worker before 503")
    max_upload_mb: float = Field(
        default=64, gt=0, description="largest request body, checked while streaming"
    )
    sync_max_frames: int = Field(default=3000, ge=1, description="longest clip POST /v1/retarget accepts")
    job_max_frames: int = Field(default=200_000, ge=1, description="longest clip POST /v1/jobs accepts")
    max_nodes_per_motion: int = Field(default=2000, ge=1, description="most animated nodes in one motion")
    request_timeout_s: float = Field(
        default=120.0, gt=0, description="a synchronous task running longer is killed"
    )
    job_timeout_s: float = Field(default=1800.0, gt=0, description="a job task running longer is killed")
    max_queued_jobs: int = Field(
        default=256, ge=1, description="jobs queued or running per service before 503"
    )
    tenant_max_tasks: int = Field(
        default=0,
        ge=0,
        description="tasks one tenant may have running or waiting in the pool (429 beyond); 0 = no fixed "
        "cap: its fair share while other tenants use the pool, the whole pool when it is alone",
    )
    tenant_max_frames: int = Field(
        default=0, ge=0, description="frames of one tenant's running and waiting retargets (429); 0 = no cap"
    )
    tenant_max_rigs: int = Field(
        default=0, ge=0, description="rigs one tenant may have stored (409 beyond); 0 = no cap"
    )
    tenant_max_stored_mb: float = Field(
        default=0,
        ge=0,
        description="bytes of uploads one tenant may have stored, MiB (409 beyond); 0 = no cap",
    )
    idempotency_key_ttl_s: float = Field(
        default=86_400.0,
        gt=0,
        description="an Idempotency-Key of POST /v1/jobs is remembered this long (then it names a new job)",
    )
    tenant_requests_per_minute: int = Field(
        default=0, ge=0, description="/v1 requests per tenant per minute (429 + Retry-After); 0 = no cap"
    )
    api_keys: SecretStr = Field(
        default=SecretStr(""), description='"tenant:key,tenant:key"; empty = open mode'
    )
    metrics_key: SecretStr = Field(
        default=SecretStr(""),
        description="with API keys on: the bearer key GET /metrics needs; empty = any tenant's API key",
    )
    metrics_public: bool = Field(
        default=False, description="GET /metrics without a key even when API keys are on"
    )
    database_url: SecretStr = Field(
        default=SecretStr(""),
        description="postgresql://… shared by every replica; empty = the embedded SQLite file in data_dir",
    )
    job_lease_s: float = Field(
        default=30.0, gt=0, description="PostgreSQL: a running job whose replica stops renewing is retried"
    )
    stream_max_behind: int = Field(
        default=4,
        ge=0,
        le=1000,
        description="frames of one /v1/stream that may wait for a worker; beyond, the oldest are answered "
        "dropped",
    )
    stream_max_per_tenant: int = Field(
        default=8, ge=1, description="open /v1/stream connections per tenant (close code 4429 beyond)"
    )
    stream_idle_s: float = Field(
        default=30.0, gt=0, description="a /v1/stream that sends nothing this long is closed (4408)"
    )
    stream_max_message_kb: float = Field(
        default=64, gt=0, description="largest /v1/stream message, KiB (close code 1009 beyond)"
    )
    model: Path = Field(default=DEFAULT_MODEL, description="ONNX ASRN; manifest.json must sit next to it")
    cors_origins: str = Field(default="", description="comma-separated allowed origins; empty = CORS off")
    max_rig_nodes: int = Field(
        default=DEFAULT_LIMITS.max_nodes, ge=1, description="nodes in one uploaded rig"
    )
    max_rig_vertices: int = Field(
        default=DEFAULT_LIMITS.max_vertices, ge=1, description="vertices of all meshes of one rig"
    )
    max_rig_faces: int = Field(
        default=DEFAULT_LIMITS.max_faces, ge=1, description="faces of all meshes of one rig"
    )
    max_rig_skin_joints: int = Field(
        default=DEFAULT_LIMITS.max_skin_joints, ge=1, description="joints of all skins of one rig"
    )
    max_rig_animations: int = Field(
        default=DEFAULT_LIMITS.max_animations, ge=0, description="animations in one rig"
    )
    max_rig_json_depth: int = Field(
        default=DEFAULT_LIMITS.max_json_depth, ge=4, le=512, description="nesting of a rig's glTF JSON"
    )
    max_rig_json_values: int = Field(
        default=DEFAULT_LIMITS.max_json_values,
        ge=1000,
        description="values (objects, arrays, list items) in a rig's glTF JSON, counted before it is parsed",
    )
    max_rig_data_uri_mb: float = Field(
        default=DEFAULT_LIMITS.max_data_uri_bytes / 2**20, gt=0, description="decoded size of one data: URI"
    )

    @field_validator("api_keys", mode="after")
    @classmethod
    def _check_keys(cls, value: SecretStr) -> SecretStr:
        parse_api_keys(value.get_secret_value())
        return value

    def tenant_keys(self) -> dict[str, str]:
        """``{key: tenant}``; empty in open mode."""
        return parse_api_keys(self.api_keys.get_secret_value())

    @property
    def open_mode(self) -> bool:
        return not self.tenant_keys()

    def read_limits(self) -> ReadLimits:
        """The reader limits every upload is registered under (``S2H_MAX_RIG_*``)."""
        return ReadLimits(
            max_nodes=self.max_rig_nodes,
            max_vertices=self.max_rig_vertices,
            max_faces=self.max_rig_faces,
            max_skin_joints=self.max_rig_skin_joints,
            max_animations=self.max_rig_animations,
            max_json_depth=self.max_rig_json_depth,
            max_json_values=self.max_rig_json_values,
            max_data_uri_bytes=int(self.max_rig_data_uri_mb * 2**20),
        )

    def max_frames(self, *, sync: bool) -> int:
        """The longest clip a retarget may have: the sync or the job limit."""
        return self.sync_max_frames if sync else self.job_max_frames

    @property
    def tenant_max_stored_bytes(self) -> int:
        return int(self.tenant_max_stored_mb * 1024 * 1024)

    @property
    def stream_max_message_bytes(self) -> int:
        return int(self.stream_max_message_kb * 1024)

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)


def parse_api_keys(raw: str) -> dict[str, str]:
    """Parse ``"tenant:key,tenant:key"`` into ``{key: tenant}``; the error never echoes a key."""
    out: dict[str, str] = {}
    for n, item in enumerate(part.strip() for part in raw.split(",")):
        if not item:
            continue
        tenant, sep, key = item.partition(":")
        tenant, key = tenant.strip(), key.strip()
        if not sep or not tenant or not key:
            raise ValueError(f"S2H_API_KEYS entry {n} is not 'tenant:key'")
        if key in out and out[key] != tenant:
            raise ValueError(f"S2H_API_KEYS entry {n} reuses another tenant's key")
        out[key] = tenant
    return out
