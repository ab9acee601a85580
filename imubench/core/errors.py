"""The error a user can fix: what was asked for is not valid (a bad option value, an unusable input).

The CLI prints a :class:`UsageError`'s message on one line and exits 2; any other exception is a
bug and shows its traceback. It is a ``ValueError``, so API callers that catch those still do.
"""
from __future__ import annotations

__all__ = ["UsageError"]


class UsageError(ValueError):
    """Bad input from the user: the message says what is wrong and what would be valid."""
