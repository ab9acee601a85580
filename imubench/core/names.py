"""Registry names: canonical form and the error for unknown names (shared by all registries)."""
from __future__ import annotations

import difflib

__all__ = ["canonical_name", "UnknownNameError"]


def canonical_name(name: str) -> str:
    """Registered names are lower-case; lookups are case-insensitive (``modelA`` = ``modela``)."""
    return name.strip().lower()


class UnknownNameError(KeyError):
    """A name that is not registered; the message lists the valid ones."""

    def __init__(self, kind: str, name: str, valid: list[str], plural: str | None = None):
        self.kind, self.name, self.valid = kind, name, valid
        close = difflib.get_close_matches(name.lower(), valid, n=3)
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        super().__init__(f"unknown {kind} '{name}'.{hint} Valid {plural or kind + 's'}: {', '.join(valid)}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]
