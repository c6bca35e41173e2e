"""Text from a file, made safe to print: :func:`printable`.

A name read from a URDF, a TOML or a force file can hold a newline (which would start a line of its own,
say a forged ``smrac: certificate holds`` among a run's warnings), a carriage return, an escape sequence
or a C1 control character that a terminal acts on, a Unicode line separator, or a bidirectional override
that reorders what is shown. :func:`printable` writes each of those as its Python escape, so that what a
name prints is one line of visible characters, and cuts it to a bounded length.
"""

from __future__ import annotations

import unicodedata

__all__ = ["NAME_LIMIT", "one_line", "printable"]

NAME_LIMIT = 80  # characters of a name shown; a longer one is cut, ending in "…"
# Cc: C0, DEL and C1 controls; Cf: format characters (bidi overrides, zero-width); Zl, Zp: U+2028, U+2029;
# Cs: lone surrogates (which cannot be encoded to print)
_ESCAPED = frozenset({"Cc", "Cf", "Zl", "Zp", "Cs"})


def printable(name: object, limit: int = NAME_LIMIT) -> str:
    """``name`` as text with every control, format and line-separator character escaped, at most ``limit``
    characters (cut with "…").

    >>> printable("ee\\nsmrac: certificate holds")
    'ee\\\\nsmrac: certificate holds'
    >>> printable("a\\x85b\\u2028c")
    'a\\\\x85b\\\\u2028c'
    """
    text = one_line(name)
    return text if len(text) <= limit else text[: max(limit - 1, 0)] + "…"


def one_line(text: object) -> str:
    """``text`` with every control, format and line-separator character escaped, uncut: a message that
    may quote a name, printed as the one line it is meant to be (``"a\\nb"`` for ``"a\nb"``)."""
    return "".join(_escape(c) if unicodedata.category(c) in _ESCAPED else c for c in str(text))


def _escape(c: str) -> str:
    """The escape of one character, as ``repr`` writes it (``\\n``, ``\\x85``, ``\\u2028``)."""
    shown = repr(c)[1:-1]
    if shown == c:  # repr keeps some format characters as they are (U+200B...): escape them all the same
        code = ord(c)
        shown = f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"
    return shown
