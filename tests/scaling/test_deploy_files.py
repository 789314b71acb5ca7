"""The deployment files agree with the service: probe paths are real routes, ports and users match the
image, the migration command exists, compose's replicas share one database behind the load balancer.
(The images are not built here — no container engine — see docs/scaling.md.)"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import yaml

from service.main import create_app
from service.settings import Settings

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def _docs(path: Path) -> list[dict[str, object]]:
    return [d for d in yaml.safe_load_all(path.read_text()) if d]


def _routes() -> set[str]:
    return set(create_app(Settings()).openapi()["paths"])


def test_kubernetes_manifests() -> None:
    kinds = {d["kind"]: d for f in sorted((DOCKER / "k8s").glob("*.yaml")) for d in _docs(f)}
    assert {"Deployment", "Service", "HorizontalPodAutoscaler", "Job", "PodDisruptionBudget"} <= set(kinds)
    deployment = kinds["Deployment"]
    pod = deployment["spec"]["template"]["spec"]  # type: ignore[index]
    (container,) = pod["containers"]
    routes = _routes()
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz" in routes
    assert container["livenessProbe"]["httpGet"]["path"] == "/healthz" in routes
    assert container["ports"][0]["containerPort"] == 8000
    env = {e["name"] for e in container["env"]}
    assert {"S2H_DATABASE_URL", "S2H_API_KEYS"} <= env and set(env) <= set(_setting_envs())
    assert pod["securityContext"]["runAsNonRoot"] and pod["securityContext"]["runAsUser"] == 10001
    hpa = kinds["HorizontalPodAutoscaler"]["spec"]  # type: ignore[index]
    assert hpa["scaleTargetRef"]["name"] == deployment["metadata"]["name"]  # type: ignore[index]
    job = kinds["Job"]["spec"]["template"]["spec"]["containers"][0]  # type: ignore[index]
    assert job["command"][:2] == ["python", "-m"]
    assert hasattr(importlib.import_module(job["command"][2]), "main")


def test_dockerfile_and_compose() -> None:
    dockerfile = (DOCKER / "Dockerfile").read_text()
    assert len(re.findall(r"^FROM ", dockerfile, re.M)) >= 2  # multi-stage
    assert re.search(r"^USER 10001", dockerfile, re.M) and "HEALTHCHECK" in dockerfile
    assert "/healthz" in dockerfile and "asrn.onnx" in dockerfile
    compose = _docs(DOCKER / "compose.yml")[0]
    services = compose["services"]
    assert isinstance(services, dict)
    replicas = [name for name, s in services.items() if s.get("command") is None and "build" in s]
    assert len(replicas) == 2
    urls = {services[r]["environment"]["S2H_DATABASE_URL"] for r in replicas}
    assert len(urls) == 1 and "@postgres:" in next(iter(urls))
    nginx = (DOCKER / "nginx.conf").read_text()
    assert all(f"server {r}:8000" in nginx for r in replicas)


def _setting_envs() -> list[str]:
    return [f"S2H_{name.upper()}" for name in Settings.model_fields]
