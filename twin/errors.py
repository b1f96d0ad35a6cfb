"""Errors that the CLI reports on one line with exit code 2 (bad input, bad files)."""

from __future__ import annotations


class UsageError(ValueError):
    """Bad input from a user: the message says what was wrong and what is allowed."""
