"""SHA-256 of input files, read-only and in chunks."""

from __future__ import annotations

import hashlib
from pathlib import Path

from .model import HeadingImportError, open_input


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_input(path: str | Path) -> str | None:
    """The SHA-256 of a file as the import would read it (``open_input``: a regular file within
    the size limit, read-only), or None when the import would refuse it (missing, a FIFO, a
    device, too large, unreadable): a candidate the import cannot read is no candidate."""
    p = Path(path)
    h = hashlib.sha256()
    try:
        with open_input(p.name or str(p), p) as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except (HeadingImportError, OSError):
        return None
    return h.hexdigest()
