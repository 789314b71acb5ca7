"""Shared at the bottom of every layer: the typed errors (problem+json) and the byte-bounded LRU."""
