"""Error messages for a terminal: one line each, whatever the names they quote."""

from __future__ import annotations

import unicodedata


def one_line(text: str) -> str:
    """An error message as one line: a line break or control character in a name (a JSON key, a
    run name, a file name) is shown escaped, so stderr has exactly one line per error."""
    return "".join(
        c.encode("unicode_escape").decode("ascii") if unicodedata.category(c) in ("Cc", "Zl", "Zp") else c
        for c in text
    )
