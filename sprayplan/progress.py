"""A small progress bar on stderr for work that takes over a second."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

__all__ = ["ProgressBar", "progress"]

T = TypeVar("T")


def progress(items: Iterable[T], total: int | None = None, label: str = "",
             stream=None, min_interval: float = 0.1) -> Iterator[T]:
    """Yield ``items`` while drawing ``label [#####.....] k/n  elapsed`` on stderr.

    Draws only when stderr is a terminal or the environment variable SPRAYPLAN_PROGRESS=1,
    so that logs and tests stay clean.
    """
    import os

    stream = stream or sys.stderr
    show = os.environ.get("SPRAYPLAN_PROGRESS") == "1" or getattr(stream, "isatty", lambda: False)()
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = 0
    start = last = time.monotonic()
    k = 0
    for k, item in enumerate(items, 1):
        yield item
        now = time.monotonic()
        if show and (now - last >= min_interval or k == total):
            last = now
            frac = k / total if total else 0.0
            bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
            stream.write(f"\r{label} [{bar}] {k}/{total or '?'}  {now - start:5.1f} s")
            stream.flush()
    if show and k:
        stream.write("\n")
        stream.flush()


class ProgressBar:
    """A bar driven by callbacks: ``bar.update(done, total)``, then ``bar.close()``."""

    def __init__(self, label: str = "", stream=None, min_interval: float = 0.1) -> None:
        import os

        self.stream = stream or sys.stderr
        self.label = label
        self.show = os.environ.get("SPRAYPLAN_PROGRESS") == "1" or getattr(self.stream, "isatty", lambda: False)()
        self.start = self.last = time.monotonic()
        self.min_interval = min_interval
        self.drawn = False

    def update(self, done: int, total: int) -> None:
        """Draw ``done`` of ``total``."""
        now = time.monotonic()
        if not self.show or (now - self.last < self.min_interval and done != total):
            return
        self.last = now
        frac = done / total if total else 0.0
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        self.stream.write(f"\r{self.label} [{bar}] {done}/{total}  {now - self.start:5.1f} s")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """End the line."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
