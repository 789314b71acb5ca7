"""The command line: ``s2h serve | openapi | inspect | retarget``."""

from service.cli.main import main

__all__ = ["main"]
