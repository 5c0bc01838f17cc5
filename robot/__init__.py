"""Placement trials of the benchmark (not built yet)."""
