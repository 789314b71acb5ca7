# s2h service image: docker build -f docker/Dockerfile -t s2h .   (build context = the repository root)
# Stage 1 builds a virtual environment from the pinned lock (with the package's C kernels); stage 2 is the
# slim runtime: non-root, the shipped ASRN model baked in, assimp for FBX uploads, a HEALTHCHECK on
# /healthz.

FROM python:3.11-slim-bookworm AS build
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
# a C compiler for the package's one extension (service/geometry/_kernels.c)
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/* \
    && python -m venv /opt/s2h
COPY pyproject.toml setup.py requirements.lock README.md ./
COPY service ./service
COPY models/__init__.py ./models/__init__.py
RUN /opt/s2h/bin/pip install --no-cache-dir -c requirements.lock '.[postgres]' \
    && /opt/s2h/bin/python -c "import service.store.postgres, service.main"

FROM python:3.11-slim-bookworm AS runtime
# assimp converts FBX uploads to glTF (service/rigs/readers); nothing else comes from apt
RUN apt-get update \
    && apt-get install -y --no-install-recommends assimp-utils \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --system --gid 10001 s2h \
    && useradd --system --uid 10001 --gid s2h --home-dir /var/lib/s2h --create-home s2h
COPY --from=build /opt/s2h /opt/s2h
COPY models/asrn.onnx models/manifest.json /opt/s2h-model/
ENV PATH=/opt/s2h/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    S2H_HOST=0.0.0.0 \
    S2H_PORT=8000 \
    S2H_DATA_DIR=/var/lib/s2h \
    S2H_MODEL=/opt/s2h-model/asrn.onnx
USER 10001:10001
WORKDIR /var/lib/s2h
EXPOSE 8000
# liveness only (the process answers); readiness (/readyz: model, pool, store) is the orchestrator's probe
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"]
# open mode (no S2H_API_KEYS) refuses a non-loopback host: deployments set S2H_API_KEYS
CMD ["s2h", "serve"]
