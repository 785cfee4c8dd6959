"""Progress and cancellation between the steps of a reconstruction."""

from __future__ import annotations

import threading
from collections.abc import Callable

from ..errors import CancelledError

# ---------------------------------------------------------------------------------------------------
# Progress and cancellation


ProgressCallback = Callable[[float, str], None]


class Steps:
    """Reports progress through the caller's callback and honours the cancel event between steps."""

    def __init__(self, progress: ProgressCallback | None, cancel: threading.Event | None):
        self.progress, self.cancel = progress, cancel

    def check(self) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise CancelledError("reconstruction cancelled")

    def report(self, fraction: float, message: str) -> None:
        self.check()
        if self.progress is not None:
            self.progress(float(min(max(fraction, 0.0), 1.0)), message)


