"""Tests of service.geometry (pure numpy core)."""
