"""Open RINEX files: plain text, gzip (.gz) and Hatanaka-compressed (CRINEX, .crx/.??d, .Z)."""

from __future__ import annotations

import gzip
from pathlib import Path

from ...errors import InputFileError


def read_rinex_bytes(path: str | Path) -> bytes:
    """Return the uncompressed RINEX text of ``path`` as bytes.

    Handles gzip and Unix-compress wrappers and Hatanaka compression (through the ``hatanaka``
    package), recognised by content, not only by name. Raises :class:`InputFileError` for a
    missing, unreadable or empty file.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "file not found")
    if p.is_dir():
        raise InputFileError(p, "is a directory, not a RINEX file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFileError(p, f"cannot read: {exc.strerror}") from None
    if not raw:
        raise InputFileError(p, "file is empty")
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise InputFileError(p, f"corrupt gzip data: {exc}") from None
    if raw[:2] == b"\x1f\x9d" or b"COMPACT RINEX FORMAT" in raw[:200]:
        try:
            import hatanaka

            raw = hatanaka.decompress(raw)
        except Exception as exc:  # hatanaka raises assorted errors on bad input
            raise InputFileError(p, f"cannot decompress (Hatanaka/compress): {exc}") from None
        if isinstance(raw, str):
            raw = raw.encode("ascii", errors="replace")
    if raw.isspace():
        raise InputFileError(p, "file is empty")
    return raw
