"""The package's one error base: every problem a user can cause derives from :class:`TradespaceError`.

A ``TradespaceError`` is a message for a person (one line, naming the input and what is wrong);
the CLI prints it as ``tradespace: error: <message>`` and exits with code 2. Anything else that
escapes is a bug in tradespace, never in the input.

:class:`InputError` is an invalid value (orbital elements, flight times, a horizon, a file's
content); it is also a ``ValueError``, so library callers may catch it as one.
"""

from __future__ import annotations


class TradespaceError(Exception):
    """A user-facing problem, printed as one line (exit code 2 on the CLI)."""


class InputError(TradespaceError, ValueError):
    """An invalid input value: one line naming the value and the rule it breaks."""
