"""The ``s2h`` command line: ``serve`` (the HTTP service), ``openapi`` (print the API schema),
``rig inspect FILE`` (register a rig file and print its record as JSON), ``retarget`` and ``stream``."""

from __future__ import annotations

import argparse
import copy
import json
import sys
from typing import Any

from service.cli import retarget as cli_retarget
from service.cli import stream as cli_stream
from service.settings import LOOPBACK_HOSTS, Settings


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="s2h", description="Semantics-preserving hand retargeting")
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="run the HTTP service")
    serve.add_argument("--host", default=None)
    serve.add_argument("--port", type=int, default=None)
    openapi = sub.add_parser("openapi", help="write the OpenAPI schema (JSON) to stdout or a file")
    openapi.add_argument("--output", "-o", default=None)
    rig = sub.add_parser("rig", help="rig files").add_subparsers(dest="rig_command", required=True)
    inspect = rig.add_parser("inspect", help="register a rig file and print its record (JSON)")
    inspect.add_argument("file")
    retarget = cli_retarget.add_parser(sub)
    stream = cli_stream.add_parser(sub)
    args = parser.parse_args(argv)

    if args.command == "serve":
        import uvicorn

        from service.api.protocol import protocol_class
        from service.main import create_app

        settings = Settings()
        host = args.host or settings.host
        port = args.port or settings.port
        if settings.open_mode and host not in LOOPBACK_HOSTS:
            sys.stderr.write(
                f"s2h: refusing to serve on {host} without S2H_API_KEYS (open mode binds loopback only)\n"
            )
            return 2
        app = create_app(settings)
        shown = f"[{host}]" if ":" in host else host
        app.state.base_url = f"http://{shown}:{port}"  # for the start-up line of links
        uvicorn.run(
            app,
            host=host,
            port=port,
            log_level="info",
            log_config=log_config(),
            http=protocol_class(),  # a request uvicorn cannot parse is a problem+json 400 too
            ws_max_size=settings.stream_max_message_bytes,  # /v1/stream: a bigger message closes (1009)
        )
    elif args.command == "openapi":
        from service.main import create_app

        text = openapi_text(create_app(Settings()).openapi())
        if args.output:
            with open(args.output, "w", encoding="utf-8") as f:
                f.write(text)
        else:
            sys.stdout.write(text)
    elif args.command == "rig":
        from service.rigs.register import rig_inspect

        return rig_inspect(args.file)
    elif args.command == "retarget":
        return cli_retarget.run(args, retarget)
    elif args.command == "stream":
        return cli_stream.run(args, stream)
    return 0


def log_config() -> dict[str, Any]:
    """uvicorn's logging, with the service's own ``s2h.*`` loggers at INFO on the same handler."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["loggers"]["s2h"] = {"handlers": ["default"], "level": "INFO", "propagate": False}
    return config


def openapi_text(schema: dict[str, object]) -> str:
    """The committed snapshot's exact form (clients/openapi.json)."""
    return json.dumps(schema, indent=2, sort_keys=True, ensure_ascii=False) + "\n"
