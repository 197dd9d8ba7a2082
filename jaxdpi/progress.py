"""A dependency-free progress bar for long host-driven runs (written to stderr)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, label) as bar: bar.update(done)``; silent when disabled."""

    def __init__(self, total, label="", enabled=True, stream=None, unit="steps"):
        self.total = max(int(total), 1)
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.unit = unit
        self.start = time.perf_counter()
        self.done = 0

    def update(self, done):
        self.done = int(done)
        if not self.enabled:
            return
        frac = min(self.done / self.total, 1.0)
        elapsed = time.perf_counter() - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        bar = "#" * int(30 * frac)
        self.stream.write(
            f"\r{self.label} [{bar:<30}] {100 * frac:5.1f}% {self.done}/{self.total} {self.unit} "
            f"{rate:.3g}/s eta {eta:.0f}s "
        )
        self.stream.flush()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
        return False
