"""What every gcs subcommand shares: the error a person can act on, the way gcs
prints, and its exit codes."""
from __future__ import annotations

EXIT_OK = 0             # done
EXIT_FAILED = 1         # refused or failed (the vehicle's reason is printed): a CliError
EXIT_BAD_INPUT = 2      # a bad command line (argparse exits with it)
EXIT_INTERRUPTED = 130  # Ctrl-C


class CliError(Exception):
    """A failure with a message a person can act on (exit 1)."""


def say(text: str) -> None:
    print(text, flush=True)
