"""One progress reporter for runs and studies: what is done of how much, the elapsed time and an estimate.

On a terminal it rewrites one line (after ``after_s`` seconds, so short jobs show nothing); elsewhere (a log
file, a batch system) it writes a line at every tenth of the work.
"""

from __future__ import annotations

import sys
import time

#: a job shorter than this shows no progress
PROGRESS_AFTER_S = 2.0
#: no estimate before this share of the work is done (a run's first IDA steps, at t ~ 1e-8 after seconds of
#: inflation, would extrapolate to years)
ESTIMATE_AFTER = 0.01


def isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except Exception:
        return False


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


class Progress:
    """``update(done, total, text)`` shows ``text`` with the elapsed time and, once ``ESTIMATE_AFTER`` of the
    work is done, an estimate of the time left (linear in ``done``)."""

    def __init__(self, enabled: bool = True, stream=None, after_s: float | None = None, tty: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = isatty(self.stream) if tty is None else tty
        self.after_s = PROGRESS_AFTER_S if after_s is None else after_s
        self.start = time.monotonic()
        self.shown = False
        self._tenth = -1

    def elapsed(self) -> float:
        return time.monotonic() - self.start

    def line(self, done: float, total: float, text: str) -> str:
        el = self.elapsed()
        eta = ""
        if 0 < done < total and done >= ESTIMATE_AFTER * total:
            eta = f", about {_duration(el / done * (total - done))} to go"
        return f"{text}  [{_duration(el)}{eta}]"

    def update(self, done: float, total: float, text: str) -> None:
        if not self.enabled or self.elapsed() <= self.after_s:
            return
        try:
            if self.tty:
                self.stream.write("\r" + self.line(done, total, text) + "   ")
            else:
                tenth = int(10 * done / total) if total > 0 else 10
                if tenth == self._tenth:
                    return
                self._tenth = tenth
                self.stream.write(self.line(done, total, text) + "\n")
            self.stream.flush()
            self.shown = True
        except Exception:  # a closed stream: no more progress
            self.enabled = False

    def close(self) -> None:
        if self.shown and self.tty:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except Exception:
                pass
