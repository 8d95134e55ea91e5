"""Values quoted in error messages, cut short: a file's bad value is named, never printed whole.

A value read from a file can be huge (a megabyte string) or, through YAML aliases, a tree whose full repr is
gigabytes; `quote` never builds more than a bounded part of it.
"""

from __future__ import annotations

import reprlib

MAX_QUOTE_CHARS = 40

_REPR = reprlib.Repr()
_REPR.maxlevel = 2
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 4
_REPR.maxstring = _REPR.maxlong = _REPR.maxother = MAX_QUOTE_CHARS


def quote(value) -> str:
    """repr(value) for a message, at most about MAX_QUOTE_CHARS characters per part and a few levels deep ('...')."""
    try:
        text = _REPR.repr(value)
    except ValueError:  # an int past Python's digit limit for str()
        return f"a {type(value).__name__} too long to print"
    return text if len(text) <= 4 * MAX_QUOTE_CHARS else text[: 4 * MAX_QUOTE_CHARS] + "..."
