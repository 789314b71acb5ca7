"""s2h: semantics-preserving hand-animation retargeting (Semantics2Hands method, see docs/)."""

__version__ = "0.1.0"
