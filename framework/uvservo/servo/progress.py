"""Progress of a servo run on a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """One self-overwriting status line, at most five updates a second."""

    def __init__(self, total: int, stream: TextIO | None = None):
        self.total = total
        self.stream = stream or sys.stderr
        self.last = 0.0

    @classmethod
    def on_terminal(cls, total: int, enabled: bool) -> "Progress | None":
        """A progress line when ``enabled`` and standard error is a terminal, else None."""
        return cls(total) if enabled and sys.stderr.isatty() else None

    def show(self, k: int, feature_error: float, image_error_px: float) -> None:
        now = time.monotonic()
        if now - self.last > 0.2:
            self.last = now
            self.stream.write(
                f"\r  step {k}/{self.total}  feature error {feature_error:.3e}  image error {image_error_px:.3e} px   "
            )
            self.stream.flush()

    def done(self) -> None:
        self.stream.write("\n")
        self.stream.flush()
