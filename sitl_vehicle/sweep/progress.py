"""The sweep's progress bar on stderr: runs done of all, how many did not land, how
many raised, the rate and the time left. On a terminal it redraws one line; into a
file or a pipe it writes a line at most every 10 s (and the last one)."""
from __future__ import annotations

import time


def eta_text(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    s = int(round(seconds))
    h, m = divmod(s, 3600)
    m, s = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


def bar_text(total: int, done: int, not_landed: int, errors: int, rate_per_s: float,
             width: int = 24) -> str:
    """One line of the bar (pure, for the tests)."""
    frac = done / total if total else 1.0
    fill = int(round(frac * width))
    left = (total - done) / rate_per_s if rate_per_s > 0 else float("nan")
    return (f"[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs, "
            f"{not_landed} not landed, {errors} errors, {rate_per_s:.1f} runs/s, "
            f"ETA {eta_text(left if done < total else 0.0)}")


class Progress:
    def __init__(self, total: int, done_before: int, stream, line_every_s: float = 10.0):
        self.total, self.done = total, done_before
        self.before = done_before
        self.not_landed = self.errors = 0
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.every = line_every_s
        self._last = -1e9
        if done_before:
            print(f"sweep: {done_before} of {total} runs already done, resuming",
                  file=stream, flush=True)

    def update(self, success: bool, error: bool) -> None:
        self.done += 1
        self.not_landed += not success
        self.errors += error
        self._draw(False)

    def _draw(self, last: bool) -> None:
        now = time.perf_counter()
        if not self.tty and not last and now - self._last < self.every:
            return
        self._last = now
        rate = (self.done - self.before) / max(now - self.t0, 1e-9)
        text = bar_text(self.total, self.done, self.not_landed, self.errors, rate)
        end = "\n" if (last or not self.tty) else ""
        print(("\r" if self.tty else "") + text, end=end, file=self.stream, flush=True)

    def finish(self) -> None:
        self._draw(True)
