"""A progress report for long host-driven runs (stderr): a tqdm bar on a terminal, a few
plain lines in a log.

On a terminal the bar redraws in place (tqdm). When stderr is a file or a pipe there are
no carriage returns: one line at every 10 % and a last one. The rate and the ETA start
from the first update (the first chunk, which includes compilation, is left out). A run
that stops early (converged, settled) closes its bar at 100 %; an interrupted one shows
where it stopped.
"""

from __future__ import annotations

import math
import sys
import time


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """``with Progress(total, label) as bar: bar.update(done)``; silent when disabled.

    Args:
        total: the amount of work (steps, chunks, simulated microseconds...).
        label: the text in front of the bar. enabled: False draws nothing.
        stream: where to write (default ``sys.stderr``). unit: the unit of ``total``.
        initial: work already done (a resumed run).
        tty: force terminal (True) or log (False) rendering; default: ``stream.isatty()``.
    """

    def __init__(
        self, total, label="", enabled=True, stream=None, unit="steps", initial=0, tty=None
    ):
        self.total = max(float(total), 1e-300)
        self.label = label
        self.enabled = bool(enabled)
        self.stream = stream or sys.stderr
        self.unit = unit
        self.done = float(initial)
        self.start = time.perf_counter()
        self._base = None  # (time, done) at the first update: the rate starts there
        self._next_line = 0.1
        self._closed = False
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self._bar = None
        if self.enabled and tty:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                initial=initial,
                desc=label,
                unit=unit,
                file=self.stream,
                dynamic_ncols=True,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit} "
                "[{elapsed}{postfix}]",
            )

    # ---------------------------------------------------------------- rate and ETA
    def rate(self) -> float:
        """Work per second since the first update (nan before the second)."""
        if self._base is None:
            return float("nan")
        t0, d0 = self._base
        dt = time.perf_counter() - t0
        return (self.done - d0) / dt if dt > 0 and self.done > d0 else float("nan")

    def eta(self) -> float:
        r = self.rate()
        return (self.total - self.done) / r if r > 0 else float("nan")

    # ---------------------------------------------------------------- drawing
    def update(self, done):
        """Set the work done so far (absolute, not an increment)."""
        self.done = float(done)
        if self._base is None:
            self._base = (time.perf_counter(), self.done)
        if not self.enabled or self._closed:
            return
        if self._bar is not None:
            self._bar.n = done
            self._bar.set_postfix_str(f", eta {_clock(self.eta())}", refresh=False)
            self._bar.refresh()
        elif self.done / self.total >= self._next_line - 1e-12 and self.done < self.total:
            self._line()
            self._next_line = math.floor(10 * self.done / self.total + 1e-9) / 10 + 0.1

    def _line(self):
        frac = min(self.done / self.total, 1.0)
        r = self.rate()
        rate = f", {r:.3g} {self.unit}/s" if r > 0 else ""
        eta = f", eta {_clock(self.eta())}" if self.done < self.total else ""
        elapsed = _clock(time.perf_counter() - self.start)
        self.stream.write(
            f"{self.label}: {100 * frac:3.0f}% {self.done:g}/{self.total:g} {self.unit} "
            f"[{elapsed}{rate}{eta}]\n"
        )
        self.stream.flush()

    def write(self, text: str, file=None):
        """Print a line (default to stdout) without breaking a bar on the terminal."""
        file = sys.stdout if file is None else file
        if self._bar is not None and not self._closed:
            self._bar.write(text, file=file)
        else:
            print(text, file=file, flush=True)

    def close(self, complete=True):
        """End the report; ``complete`` moves it to 100 % (a run that stopped early)."""
        if self._closed:
            return
        self._closed = True
        if complete:
            self.done = max(self.done, self.total)
        if not self.enabled:
            return
        if self._bar is not None:
            if complete:
                self._bar.n = self._bar.total
            self._bar.set_postfix_str("", refresh=False)
            self._bar.refresh()
            self._bar.close()
        else:
            self._line()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(complete=exc_type is None)
        return False
