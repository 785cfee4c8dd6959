"""Seconds per named stage of a reconstruction (load model, load photos, detect, model).

The seconds go into a caller's dict as each stage ends, so that what ran before an error is still
counted (the add-on's batch adds up the attempts of a person whose bad photos are dropped).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager


class StageClock:
    """Adds the seconds of each named stage into ``seconds`` (a new dict when None)."""

    def __init__(self, seconds: dict[str, float] | None = None):
        self.seconds = seconds if seconds is not None else {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the block, counted whether it returns or raises."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, started)

    def add(self, name: str, started: float) -> None:
        """Count the seconds since ``started`` (a ``time.perf_counter()``) under ``name``."""
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - started

    def merge(self, other: StageClock) -> None:
        """Add ``other``'s seconds, stage by stage (photos timed apart, on their own threads)."""
        for name, seconds in other.seconds.items():
            self.seconds[name] = self.seconds.get(name, 0.0) + seconds
