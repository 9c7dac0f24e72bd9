"""A live progress line with rate and time-left estimate, for long commands (no dependency)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _duration(seconds: float) -> str:
    seconds = max(0, int(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


class Progress:
    """``with Progress(total, "episodes") as bar: bar.update(1, extra="...")`` redraws one line."""

    def __init__(self, total: int, unit: str, label: str = "", stream: TextIO | None = None, done: int = 0) -> None:
        self.total, self.unit, self.label = total, unit, label
        self.stream = stream or sys.stderr
        self.done = self.start_done = done
        self.start = time.monotonic()
        self._last_draw = 0.0
        self._interactive = getattr(self.stream, "isatty", lambda: False)()

    def update(self, n: int = 1, extra: str = "") -> None:
        """Count ``n`` more units; redraw at most 4 times a second (or every 5% when not a terminal)."""
        self.done += n
        now = time.monotonic()
        step = max(1, self.total // 20)
        due = now - self._last_draw > 0.25 if self._interactive else (self.done % step == 0 or self.done == self.total)
        if due:
            self._last_draw = now
            self._draw(extra)

    def line(self, extra: str = "") -> str:
        """The progress text: bar, count, rate and estimated time left."""
        elapsed = time.monotonic() - self.start
        fresh = self.done - self.start_done
        rate = fresh / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        filled = int(20 * self.done / max(1, self.total))
        eta = _duration(left) if left != float("inf") else "?"
        text = f"{self.label} [{'#' * filled}{'.' * (20 - filled)}] {self.done}/{self.total} {self.unit}"
        return f"{text}, {rate:.2f} {self.unit}/s, {_duration(elapsed)} elapsed, ETA {eta}" + (
            f", {extra}" if extra else ""
        )

    def _draw(self, extra: str) -> None:
        end = "\r" if self._interactive else "\n"
        self.stream.write(self.line(extra) + end)
        self.stream.flush()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._interactive:
            self.stream.write("\n")
            self.stream.flush()
