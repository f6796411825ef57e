"""Exceptions that carry a message meant for the user.

`PdrError` is the base; the CLI turns it into a clean message and an exit code, never a traceback.
"""
from __future__ import annotations


class PdrError(Exception):
    """Base class of every error whose message is written for the user."""


class ConfigError(PdrError):
    """An unusable parameter or configuration file (exit code 2)."""


class ManifestError(PdrError):
    """A problem in recordings.csv, segments.csv or events.csv; the message names file, row, column."""


class DataError(PdrError):
    """A recording that cannot be trusted: the message says what is wrong and what to change."""


class DiskFullError(PdrError):
    """The disk holding OUT is full: the run stops, the previous results stay in place."""
