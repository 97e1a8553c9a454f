"""Progress of a servo run on a terminal."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """One self-overwriting status line, at most five updates a second.

    Its image error is the one the convergence test judges: the largest
    distance of a point from its goal in the robust mean of the last
    ``views`` views (said on the line when more than one). The summary's
    ``final_image_error_px`` is that of the last view alone, where the run
    ended; with image noise the two differ by about the noise of a view.
    """

    def __init__(self, total: int, stream: TextIO | None = None, views: int = 1):
        self.total, self.views = total, views
        self.stream = stream or sys.stderr
        self.last = 0.0
        self._label = "image error" if views == 1 else f"image error (mean of {views} views)"

    @classmethod
    def on_terminal(cls, total: int, enabled: bool, views: int = 1) -> "Progress | None":
        """A progress line when ``enabled`` and standard error is a terminal, else None."""
        return cls(total, views=views) if enabled and sys.stderr.isatty() else None

    def show(self, k: int, feature_error: float, image_error_px: float) -> None:
        """Step ``k``, the feature error ``|s - s*|`` and the convergence test's image error, px."""
        now = time.monotonic()
        if now - self.last > 0.2:
            self.last = now
            self.stream.write(
                f"\r  step {k}/{self.total}  feature error {feature_error:.3e}  {self._label} {image_error_px:.3e} px   "
            )
            self.stream.flush()

    def done(self) -> None:
        self.stream.write("\n")
        self.stream.flush()
