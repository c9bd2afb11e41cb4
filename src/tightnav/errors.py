"""Exceptions for bad user input. The command line turns them into one-line messages."""

from __future__ import annotations

from pathlib import Path


class TightnavError(Exception):
    """Base class of errors caused by user input (files, options, configuration)."""


class InputFileError(TightnavError):
    """A file cannot be used: missing, wrong type, truncated or malformed.

    The message names the file and, where known, the 1-based line number:
    ``rover.obs:123: cannot parse epoch line``.
    """

    def __init__(self, path: str | Path, message: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class ConfigError(TightnavError):
    """A configuration key or command-line option has an invalid value."""


class DataError(TightnavError):
    """The data cannot do what was asked (no epoch to start from, no alignment possible …);
    the message says what is missing and which option would help."""
