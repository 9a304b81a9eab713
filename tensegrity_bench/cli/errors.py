"""The one exception type the CLI reports as a single ``error: ...`` line."""

from __future__ import annotations


class UserError(Exception):
    """A bad input from the user: the message says what was expected. Nothing has been written."""
