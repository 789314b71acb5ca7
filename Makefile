# s2h — every routine task is a target. `make help` lists them.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
BUILT   := requirements.lock pyproject.toml setup.py service/geometry/_kernels.c clients/python/pyproject.toml
HASH    := $(shell cat $(BUILT) | sha1sum | cut -c1-12)
RUNTIME := $(VENV)/.runtime-$(HASH)
STAMP   := $(VENV)/.installed-$(HASH)
TRAIN_STAMP := $(VENV)/.train-$(HASH)
# make serve HOST=0.0.0.0 PORT=8301 passes --host/--port; without them the S2H_HOST / S2H_PORT settings apply
HOST    ?=
PORT    ?=

.DEFAULT_GOAL := help
.PHONY: help runtime venv venv-train serve openapi test lint lint-deploy typecheck pytest fmt bench bench-geometry bench-rigs bench-hinges bench-memory bench-stream bench-suite train train-smoke evaluate examples quantize-study ceiling-study lock clean system-deps node-deps preview preview-deps chromium test-preview preview-screenshot client-ts swagger-ui fuzz fuzz-readers load audit audit-report

help: ## list the targets
	@grep -hE '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  %-16s %s\n", $$1, $$2}'

# the runtime alone (make serve): Python 3.11 and a C compiler, nothing installed as root, no Node, no PostgreSQL
$(RUNTIME):
	@t0=$$(date +%s); \
	$(PY) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null || { \
	  echo "s2h: needs Python 3.11 as $(PY) (found: $$($(PY) --version 2>&1)); try: make serve PY=python3.11" >&2; exit 1; }; \
	command -v $${CC:-cc} >/dev/null || { echo "s2h: needs a C compiler for service/geometry/_kernels.c:" \
	  "apt-get install gcc libc6-dev (Debian), xcode-select --install (macOS)" >&2; exit 1; }; \
	if [ ! -x $(BIN)/python ]; then \
	  echo "s2h: creating $(VENV) with $$($(PY) --version)"; \
	  $(PY) -m venv $(VENV) || { echo "s2h: python3 -m venv failed; Debian: apt-get install python3-venv" >&2; exit 1; }; \
	fi; \
	echo "s2h: installing the runtime into $(VENV) (pinned by requirements.lock; no dev tools) and compiling the C kernels..."; \
	$(BIN)/pip install -q --upgrade pip==25.3 \
	  && $(BIN)/pip install -q -c requirements.lock -e . \
	  && $(BIN)/pip install -q --no-deps -e clients/python \
	  || { echo "s2h: the install failed (above); make clean and retry, or see README.md (Install)" >&2; exit 1; }; \
	rm -f $(VENV)/.runtime-*; touch $@; \
	echo "s2h: runtime installed in $$(( $$(date +%s) - t0 )) s"
	@command -v assimp >/dev/null || echo "s2h: note: no assimp on PATH, so FBX uploads answer 422;" \
	  "apt-get install assimp-utils (Debian), brew install assimp (macOS)"

# everything make test needs on top: the dev tools, [embree], [postgres]; Debian packages through system-deps
$(STAMP):
	$(MAKE) --no-print-directory system-deps
	$(MAKE) --no-print-directory $(RUNTIME)
	@echo "s2h: installing the dev tools, [embree] and [postgres] into $(VENV)..."
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,embree,postgres]'
	rm -f $(VENV)/.installed-*; touch $(STAMP)

$(TRAIN_STAMP): $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,embree,postgres,train]'
	rm -f $(VENV)/.train-*; touch $(TRAIN_STAMP)

runtime: $(RUNTIME) ## create .venv with the runtime only (what make serve needs; pinned by requirements.lock)

venv: $(STAMP) ## create .venv and install the service + dev tools + [embree] + [postgres] (pinned by requirements.lock)

venv-train: $(TRAIN_STAMP) ## add the [train] extra (PyTorch) to .venv

serve: $(RUNTIME) ## install the runtime (only) and serve on S2H_HOST:S2H_PORT (127.0.0.1:8000; HOST=, PORT= override)
	$(BIN)/python -m service serve$(if $(HOST), --host $(HOST))$(if $(PORT), --port $(PORT))

openapi: $(STAMP) clients/typescript/node_modules/.s2h-installed ## regenerate the committed API snapshot clients/openapi.json (+ the TS client's types)
	$(BIN)/python -m service openapi --output clients/openapi.json
	cd clients/typescript && npm run --silent generate

test: $(TRAIN_STAMP) lint typecheck lint-deploy pytest client-ts test-preview audit-report ## install everything and run lint, type checks and the whole test suite

lint: $(STAMP) ## ruff + import rules
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

lint-deploy: $(STAMP) ## docker/: hadolint (Dockerfile), yamllint (compose, Kubernetes manifests); the images are not built here
	$(BIN)/hadolint --config docker/.hadolint.yaml docker/Dockerfile
	$(BIN)/yamllint -s -c docker/.yamllint.yaml docker

typecheck: $(STAMP) ## mypy (strict for service/geometry and the Python client)
	$(BIN)/mypy
	cd clients/python && ../../$(BIN)/mypy --strict src

pytest: $(STAMP) node-deps ## the test suite alone
	$(BIN)/pytest

system-deps: ## (make test) Debian packages, apt-get as root: a C compiler, assimp (FBX → glTF), node/npm (glTF validator, clients, preview), PostgreSQL (tests/scaling)
	@command -v cc >/dev/null || { apt-get update -q && apt-get install -y -q gcc libc6-dev; }
	@command -v assimp >/dev/null || { apt-get update -q && apt-get install -y -q assimp-utils; }
	@command -v npm >/dev/null || { apt-get update -q && apt-get install -y -q nodejs npm; }
	@command -v pg_ctl >/dev/null || ls /usr/lib/postgresql/*/bin/pg_ctl >/dev/null 2>&1 || { apt-get update -q && apt-get install -y -q postgresql; }

node-deps: tools/gltf-validate/node_modules/.s2h-installed ## the Khronos glTF validator (npm ci, pinned by package-lock)

tools/gltf-validate/node_modules/.s2h-installed: tools/gltf-validate/package.json tools/gltf-validate/package-lock.json
	cd tools/gltf-validate && npm ci --no-audit --no-fund --loglevel=error
	touch $@

preview: web/preview/node_modules/.s2h-installed ## rebuild the browser preview (web/preview) into service/static/preview
	cd web/preview && node build.mjs

preview-deps: web/preview/node_modules/.s2h-installed chromium ## three.js, esbuild, playwright-core (npm ci) + Debian's chromium

web/preview/node_modules/.s2h-installed: web/preview/package.json web/preview/package-lock.json
	cd web/preview && npm ci --no-audit --no-fund --loglevel=error
	touch $@

chromium: ## Debian's chromium for the browser tests (installed when missing; never a downloaded browser)
	@test -x /usr/bin/chromium || { apt-get update -q && apt-get install -y -q chromium; }

test-preview: $(STAMP) preview-deps ## browser preview: committed bundle up to date + end-to-end test in headless Chromium
	node --test tests/preview/bundle.test.mjs tests/preview/preview.test.mjs tests/preview/auth.test.mjs

preview-screenshot: $(STAMP) preview-deps ## re-run the browser test and write docs/preview.png
	UPDATE_SCREENSHOT=1 node --test tests/preview/preview.test.mjs

client-ts: $(STAMP) clients/typescript/node_modules/.s2h-installed ## TypeScript client: types vs clients/openapi.json, build, tests on a real server
	cd clients/typescript && npm run --silent check

clients/typescript/node_modules/.s2h-installed: clients/typescript/package.json clients/typescript/package-lock.json
	cd clients/typescript && npm ci --no-audit --no-fund --loglevel=error
	touch $@

SWAGGER_UI ?= 5.36.0
swagger-ui: ## re-vendor Swagger UI (npm swagger-ui-dist@$(SWAGGER_UI), npm pack: no install) into service/static/docs for /docs
	rm -rf /tmp/s2h-swagger-ui && mkdir -p /tmp/s2h-swagger-ui
	cd /tmp/s2h-swagger-ui && npm pack --silent swagger-ui-dist@$(SWAGGER_UI) >/dev/null && tar xzf swagger-ui-dist-$(SWAGGER_UI).tgz
	cd /tmp/s2h-swagger-ui/package && cp swagger-ui-bundle.js swagger-ui-bundle.js.LICENSE.txt swagger-ui.css \
	  favicon-32x32.png LICENSE NOTICE $(CURDIR)/service/static/docs/
	@echo "now update the version and sha256 in service/static/docs/README.md:"; sha256sum /tmp/s2h-swagger-ui/*.tgz

examples: $(RUNTIME) ## rewrite fixtures/examples/ from the CC0 fixtures (the clip, the animated GLB, the VRM 0.x and 1.0 avatars)
	$(BIN)/python tools/make_examples.py

fuzz: $(STAMP) ## long reliability runs: upload fuzzing (1500 examples x 2 strategies), schemathesis (150 per operation), 10 SIGKILL rounds
	REL_FUZZ_EXAMPLES=1500 REL_FUZZ_RANDOM=1 REL_SCHEMA_EXAMPLES=150 REL_KILL_ROUNDS=10 \
	  $(BIN)/pytest -q -s --timeout 3600 tests/reliability/test_fuzz.py tests/reliability/test_schema.py tests/reliability/test_faults.py

fuzz-readers: $(STAMP) ## coverage-guided fuzzing of the rig readers (atheris): FUZZ_S seconds (600), FUZZ_RUNS executions, FUZZ_TARGET=gltf|fbx
	$(BIN)/python tools/fuzz_readers.py --target $(or $(FUZZ_TARGET),gltf) --seconds $(or $(FUZZ_S),600) --runs $(or $(FUZZ_RUNS),-1)

load: $(STAMP) ## overload test on loopback: 200 concurrent clients x 30 s against one real server (1 worker)
	$(BIN)/python bench/load.py --clients 200 --duration 30

audit: $(STAMP) ## pip-audit of requirements.lock; fails loudly when a pin is vulnerable or cannot be audited
	$(BIN)/python tools/audit.py --require

audit-report: $(STAMP) ## (part of make test) the audit where its vulnerability service is reachable, a loud notice where not
	$(BIN)/python tools/audit.py

fmt: $(STAMP) ## format the code
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: bench-geometry bench-rigs bench-hinges bench-suite bench-memory ## all benchmarks

bench-geometry: $(STAMP) ## frames/s of FK + TBS + ASM for one hand, T = 1000
	$(BIN)/python bench/geometry.py

bench-rigs: $(STAMP) ## registration time of a 35k-vertex procedural rig and of every fixture rig
	$(BIN)/python bench/rigs.py --fixtures

bench-hinges: $(STAMP) ## error of each finger hinge (bend axis) estimate on rigs with known hinges
	$(BIN)/python bench/hinges.py --fixtures

bench-memory: $(STAMP) ## the default service's RSS with twelve 20 MiB rigs retargeted onto in turn
	$(BIN)/python bench/memory.py

bench-stream: $(STAMP) ## /v1/stream: 1 and 8 streams at 60 fps, latency send -> answer and drops
	$(BIN)/python bench/stream.py

bench-suite: $(TRAIN_STAMP) ## network vs pipeline vs HTTP, T = 30/300/3000, two hands -> docs/performance.md + .png
	$(BIN)/python bench/suite.py --write

train: $(TRAIN_STAMP) ## train the shipped ASRN from scratch on CPU (models/runs/full) and export it to models/
	$(BIN)/python -m models.train --config full
	$(BIN)/python -m models.export --ckpt models/runs/full/best.pt

train-smoke: $(TRAIN_STAMP) ## a 1–2 minute training run (models/runs/smoke); exports nothing
	$(BIN)/python -m models.train --config smoke

evaluate: $(TRAIN_STAMP) ## evaluate models/asrn.onnx vs Copy / TBS Copy on held-out rigs -> models/REPORT.md
	$(BIN)/python -m models.evaluate

quantize-study: $(TRAIN_STAMP) ## int8 / fp16 / rewritten variants of models/asrn.onnx: frames/s + S_finger (val) -> models/runs/quant (models/QUANTIZATION.md)
	$(BIN)/python -m models.quantize

ceiling-study: $(TRAIN_STAMP) ## how high S_finger can go: its per-frame optimum inside the limits, held-out rigs -> models/CEILING.md
	$(BIN)/python -m models.ceiling

lock: ## re-pin requirements.lock from a fresh resolve of pyproject.toml (all extras), in sections by use (tools/lock.py)
	rm -rf /tmp/s2h-lock && $(PY) -m venv /tmp/s2h-lock
	/tmp/s2h-lock/bin/pip install -q '.[dev,embree,postgres,train]' ./clients/python
	/tmp/s2h-lock/bin/pip freeze --exclude-editable | grep -v '^s2h' > requirements.lock
	/tmp/s2h-lock/bin/python tools/lock.py requirements.lock

clean: ## remove the virtual environment and caches
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis build service/geometry/*.so
