"""The one error hierarchy of sirius and the exit codes it maps to (docs/design.md §10).

Every failure a user can cause or meet is a :class:`SiriusError`; the command-line layer
catches exactly this type, prints its one-line message and exits with :attr:`exit_code`.
Anything else escaping a command is a bug: one line too, with exit :data:`EXIT_SOFTWARE`
(70) so a script can tell it from bad input (2); ``--debug`` shows its traceback.
"""

from __future__ import annotations

from pathlib import Path

EXIT_OK = 0
EXIT_VIOLATION = 1
EXIT_BAD_INPUT = 2
EXIT_SOFTWARE = 70  # sysexits.h EX_SOFTWARE: an internal error (a bug), not the user's input
EXIT_INTERRUPTED = 130


class SiriusError(Exception):
    """Base class of every error sirius reports to its user."""

    exit_code: int = EXIT_BAD_INPUT


class BadInputError(SiriusError):
    """Input that cannot be used: a file, an option, a configuration value (exit 2)."""

    exit_code = EXIT_BAD_INPUT


class ConfigError(BadInputError):
    """An invalid configuration value, key or file."""


class FileFormatError(BadInputError):
    """A file that is not what it claims to be: not MCAP, truncated, wrong schema, bad fields.

    Parameters
    ----------
    path
        The file at fault; it leads the message so the user knows which one.
    problem
        What is wrong with it, in a few words.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class BusError(SiriusError):
    """A CAN bus that cannot be opened, or that failed while in use (exit 2)."""

    exit_code = EXIT_BAD_INPUT


class ViolationError(SiriusError):
    """The work was done and found the input unacceptable (check violations, exit 1)."""

    exit_code = EXIT_VIOLATION


class FrameError(BadInputError):
    """A CAN frame that does not decode as the layout says (wrong DLC, bad payload)."""
