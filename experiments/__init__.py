"""Sweep configs, the sweep runner, the benchmark suite and their reports."""

__all__: list[str] = []
