"""What every gcs subcommand shares: the error a person can act on, the way gcs
prints (a plain line, or one progress line that updates in place on a terminal), and
its exit codes."""
from __future__ import annotations

import difflib
import json
import math
import signal
import sys
import time

EXIT_OK = 0             # done
EXIT_FAILED = 1         # refused or failed (the vehicle's reason is printed): a CliError
EXIT_BAD_INPUT = 2      # a bad command line (argparse exits with it) or a BadInput
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_TERMINATED = 143   # SIGTERM (128 + SIGTERM), taken as Ctrl-C is
EXIT_PIPE = 128 + signal.SIGPIPE   # the reader of stdout went away (`gcs watch | head`)


class JsonOut:
    """--json: stdout ends in exactly one JSON object. A command that writes its final
    object (its result, with any error in it) says so with ``final``; for any other
    end, an error included, gcs.cli writes {"error": ..., "exit_code": ...}."""
    written = False

    @classmethod
    def final(cls, obj: dict) -> None:
        print(json.dumps(obj), flush=True)
        cls.written = True


class CliError(Exception):
    """A failure with a message a person can act on (exit 1). gcs.api calls it
    SitlError: the base of every failure the ground station raises."""


SitlError = CliError


class BadInput(CliError):
    """A value gcs itself can judge bad before asking the vehicle (exit 2)."""


class Refused(CliError):
    """The vehicle (COMMAND_ACK, PARAM_ERROR) or the landing supervisor said no;
    ``reason`` is its own reason (the STATUSTEXTs that came with the answer)."""

    def __init__(self, message: str, reason: str = ""):
        super().__init__(message)
        self.reason = reason or message


class Timeout(CliError):
    """What was awaited did not come within its bound (vehicle time), or no answer."""


class NotRunning(CliError):
    """No system runs there (no session, its processes gone, nothing heard)."""


class CheckFailed(CliError):
    """A scripted mission's check (or gcs.api's check) did not hold; ``result`` is the
    mission's result (its checks with their details) when there is one."""

    def __init__(self, message: str, result: dict | None = None):
        super().__init__(message)
        self.result = result


def did_you_mean(name: str, known) -> str:
    """'; did you mean X?' (or 'X or Y?') for the nearest of ``known``, else ''."""
    near = difflib.get_close_matches(name, list(known), n=2, cutoff=0.8)
    return f"; did you mean {' or '.join(near)}?" if near else ""


class Output:
    """Where say() and Progress write: stdout for the command line; gcs.api points it
    at a transcript of its own (``sink``: a function of one line)."""
    sink = None


def say(text: str) -> None:
    if Output.sink is not None:
        Output.sink(text)
        return
    print(text, flush=True)


class Progress:
    """One progress line for a wait ("waiting for the hover (4 s)"): on a terminal it is
    rewritten in place with a carriage return; elsewhere (a pipe, a log file) it becomes a
    plain line at most every ``every`` seconds, so a long wait prints a few lines, not one
    per poll. ``done(text)`` ends it (clears the line on a terminal) and prints ``text``.

        p = Progress()
        while not ready():
            p.update(f"waiting for vehicle ({elapsed:.0f} s)")
        p.done("vehicle ready")
    """

    def __init__(self, stream=None, every: float = 10.0):
        self.quiet = stream is None and Output.sink is not None     # gcs.api: no lines
        self.stream = stream if stream is not None else sys.stdout
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.every = every
        self._width = 0                  # what is on the terminal line now
        self._last = -math.inf           # when the last plain line went out

    def update(self, text: str) -> None:
        if self.quiet:
            return
        if self.tty:
            pad = " " * max(0, self._width - len(text))
            self.stream.write("\r" + text + pad)
            self.stream.flush()
            self._width = len(text)
            return
        now = time.monotonic()
        if now - self._last >= self.every:
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last = now

    def done(self, text: str | None = None) -> None:
        if self.quiet:
            if text is not None:
                say(text)
            return
        if self.tty and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self._width = 0
        if text is not None:
            self.stream.write(text + "\n")
        self.stream.flush()
