"""Shared at the bottom of every layer: the typed errors (problem+json), the byte-bounded LRU and the
per-process temporary folders."""
