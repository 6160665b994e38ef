"""Progress of a study on the terminal, in Jupyter, or in a log.
"""

from __future__ import annotations

import math
import sys
import time
from typing import IO, Any

#: progress bar: redraw at most this often [s] on a terminal, print a line this often otherwise
PROGRESS_TTY_INTERVAL = 0.2


PROGRESS_LOG_INTERVAL = 10.0


class Progress:
    """Progress of a study: a tqdm bar on a terminal or in a notebook, a line every few seconds in a log.

    On a terminal or in Jupyter (a widget, via ``tqdm.auto``) the bar is tqdm's: rate, ETA,
    resizing. Written to a file or a pipe (a batch system's log) a redrawn bar would be one
    endless line of carriage returns, so there it prints a plain line every
    :data:`PROGRESS_LOG_INTERVAL` seconds and at the end.
    """

    def __init__(self, total: int, label: str, stream: IO[str] | None = None, enabled: bool = True) -> None:
        self.total = total
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        notebook = "ipykernel" in sys.modules and self.stream in (sys.stderr, sys.stdout)
        self._bar: Any = None
        if enabled and (self._tty or notebook):
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc=label, unit="run", file=self.stream,
                             mininterval=PROGRESS_TTY_INTERVAL, dynamic_ncols=True)

    def update(self, n: int) -> None:
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
            return
        if self.done == 0:
            return  # a log line saying "0 done" says nothing
        now = time.perf_counter()
        if self.enabled and (now - self._last >= PROGRESS_LOG_INTERVAL or self.done >= self.total):
            self._last = now
            elapsed = now - self.t0
            rate = self.done / elapsed if elapsed > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else math.inf
            eta_text = f"{eta:.0f} s" if math.isfinite(eta) else "?"
            self.stream.write(f"{self.label}: {self.done}/{self.total} runs, {rate:.1f} runs/s, ETA {eta_text}\n")
            self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
