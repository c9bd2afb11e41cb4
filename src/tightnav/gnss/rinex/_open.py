"""Open RINEX files: plain text, gzip (.gz) and Hatanaka-compressed (CRINEX, .crx/.??d, .Z)."""

from __future__ import annotations

import re
import warnings as _py_warnings
import zlib
from collections.abc import Iterator
from pathlib import Path

from ...errors import InputFileError

_CHUNK = 1 << 12  # compressed bytes per call: a damaged call loses its text only


def _gunzip(p: Path, raw: bytes, warnings: list[str]) -> bytes:
    """The text of every gzip member of ``raw`` (:func:`gunzip_pieces` joined)."""
    return b"".join(gunzip_pieces(p, raw, warnings))


def gunzip_pieces(p: Path, raw: bytes, warnings: list[str]) -> Iterator[bytes]:
    """The text of every gzip member of ``raw``, piece by piece as it is decompressed; a
    damaged or truncated stream keeps the text before the damage and says in ``warnings``
    where it stopped (the reader then counts the truncated epoch)."""
    n_bytes = n_lines = 0
    pos, members = 0, 0
    while pos < len(raw):
        d = zlib.decompressobj(wbits=31)
        try:
            while pos < len(raw) and not d.eof:
                before = d.copy()
                try:
                    piece = d.decompress(raw[pos : pos + _CHUNK])
                except zlib.error:
                    # again byte by byte from the state before: keep the text up to the damage
                    for b in range(pos, min(pos + _CHUNK, len(raw))):
                        piece = before.decompress(raw[b : b + 1])
                        n_bytes, n_lines = n_bytes + len(piece), n_lines + piece.count(b"\n")
                        yield piece
                    raise  # not reached: the same byte fails again
                n_bytes, n_lines = n_bytes + len(piece), n_lines + piece.count(b"\n")
                yield piece
                pos += _CHUNK
        except zlib.error as exc:
            if not members and not n_bytes:
                raise InputFileError(p, f"corrupt gzip data: {exc}") from None
            if "check" in str(exc):  # the trailer's CRC-32 or length: all text, but damaged
                warnings.append(
                    f"gzip checksum mismatch ({exc}): {n_bytes} bytes of text ({n_lines} "
                    "lines) decompressed, damaged somewhere (records that do not parse are "
                    "skipped and counted, others may be wrong)"
                )
                return
            warnings.append(
                f"damaged gzip data ({exc}): decompression stopped after {n_bytes} bytes of "
                f"text ({n_lines} lines); the rest of the file is lost"
            )
            return
        if not d.eof:
            piece = d.flush()
            n_bytes, n_lines = n_bytes + len(piece), n_lines + piece.count(b"\n")
            yield piece
            warnings.append(
                f"truncated gzip stream: decompression ended after {n_bytes} bytes "
                f"of text ({n_lines} lines); the rest of the file is lost"
            )
            return
        members += 1
        pos = min(pos, len(raw)) - len(d.unused_data)  # the end of this member
        if raw[pos:].strip(b"\0") == b"":  # padding after the last member
            break
        if raw[pos : pos + 2] != b"\x1f\x8b":
            warnings.append(f"{len(raw) - pos} bytes after the gzip data ignored")
            break


class TextStream:
    """A binary stream (``read``, ``peek``, ``close``) over the pieces of an iterator of bytes
    (:func:`gunzip_pieces`): the chunked observation reader reads a gzip file through it."""

    def __init__(self, pieces: Iterator[bytes]) -> None:
        self._pieces = pieces
        self._buf = b""

    def _fill(self, n: int) -> None:
        parts, total = [self._buf], len(self._buf)
        while total < n:
            piece = next(self._pieces, None)
            if piece is None:
                break
            parts.append(piece)
            total += len(piece)
        self._buf = b"".join(parts)

    def peek(self, n: int) -> bytes:
        """The next ``n`` bytes (fewer at the end), left to be read."""
        self._fill(n)
        return self._buf[:n]

    def read(self, n: int) -> bytes:
        """The next ``n`` bytes (fewer at the end, empty after it)."""
        self._fill(n)
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def close(self) -> None:
        """Stop the decompression."""
        close = getattr(self._pieces, "close", None)
        if close is not None:
            close()


class CrxStream(TextStream):
    """The RINEX text of a Hatanaka-compressed observation file (plain or gzip), decompressed
    as it is read: the ``crx2rnx`` program of the ``hatanaka`` package (which offers no
    incremental decompression of its own) runs with its output piped to this stream, the
    compressed text fed to it from the file (gzip: decompressed by a thread as it goes).
    :meth:`finish`, after the last read, reports what :func:`read_rinex_bytes` would: it
    raises for a failed decompression and appends crx2rnx's warnings to ``warnings``.

    Raises ImportError or AttributeError when the ``hatanaka`` package (or the helpers of
    it used here) is not there: the caller then reads the file whole."""

    def __init__(self, p: Path, gz: bool, warnings: list[str]) -> None:
        import subprocess
        import tempfile
        import threading

        import hatanaka.hatanaka as hk

        self._hk, self._p, self._warnings = hk, p, warnings
        self._err = tempfile.TemporaryFile()  # crx2rnx's messages (a file: no pipe to drain)
        self._src = None
        self._feeder: threading.Thread | None = None
        if gz:
            self._proc = hk._popen(
                "crx2rnx", ["-"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._err
            )
            self._feeder = threading.Thread(target=self._feed, args=(p,), daemon=True)
            self._feeder.start()
        else:
            self._src = open(p, "rb")  # noqa: SIM115 - closed by close()
            self._proc = hk._popen(
                "crx2rnx", ["-"], stdin=self._src, stdout=subprocess.PIPE, stderr=self._err
            )
        out = self._proc.stdout
        super().__init__(iter(lambda: out.read(1 << 16), b""))

    def _feed(self, p: Path) -> None:
        """Write the gzip file's text into crx2rnx's input (a thread)."""
        stdin = self._proc.stdin
        try:
            for piece in gunzip_pieces(p, p.read_bytes(), self._warnings):
                stdin.write(piece)
        except (OSError, ValueError, InputFileError):
            pass  # crx2rnx stopped (closed), or no gzip text: finish() reports it
        finally:
            try:
                stdin.close()
            except OSError:
                pass

    def finish(self) -> None:
        """After the text is read: crx2rnx's exit status and messages, as the whole-file
        decompression reports them."""
        if self._feeder is not None:
            self._feeder.join()
        code = self._proc.wait()
        self._err.seek(0)
        stderr = self._err.read()
        try:
            with _py_warnings.catch_warnings(record=True) as caught:
                _py_warnings.simplefilter("always")
                self._hk._check("crx2rnx", code, stderr)
        except Exception as exc:  # hatanaka raises assorted errors on bad input
            raise InputFileError(self._p, f"cannot decompress (Hatanaka/compress): {exc}") from None
        self._warnings.extend(_hatanaka_warning(str(w.message)) for w in caught)

    def close(self) -> None:
        """Stop crx2rnx (if still running) and release the files."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()
        if self._feeder is not None:
            self._feeder.join()
        for f in (self._proc.stdout, self._src, self._err):
            if f is not None:
                f.close()


def _lines_of(parts: list[bytes]) -> int:
    return sum(x.count(b"\n") for x in parts)


_SKIP_RE = re.compile(r"line (\d+)\s*:.*?next epoch found at line (\d+)", re.S)


def _hatanaka_warning(text: str) -> str:
    """A ``crx2rnx`` message as a warning of the reader (how many CRINEX lines it skipped)."""
    text = " ".join(text.split())
    m = _SKIP_RE.search(text)
    if m:
        a, b = int(m.group(1)), int(m.group(2))
        return f"Hatanaka decompression skipped CRINEX lines {a}-{b - 1} ({b - a} lines): {text}"
    return f"Hatanaka decompression: {text}"


def read_rinex_bytes(path: str | Path, warnings: list[str] | None = None) -> bytes:
    """Return the uncompressed RINEX text of ``path`` as bytes.

    Handles gzip and Unix-compress wrappers and Hatanaka compression (through the ``hatanaka``
    package), recognised by content, not only by name. Raises :class:`InputFileError` for a
    missing, unreadable or empty file. What the decompression had to skip (a damaged or
    truncated gzip stream, epochs ``crx2rnx`` skipped) is appended to ``warnings``.
    """
    if warnings is None:
        warnings = []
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
        raw = _gunzip(p, raw, warnings)
        if not raw:
            raise InputFileError(p, "file is empty (no text in the gzip data)")
    if raw[:2] == b"\x1f\x9d" or b"COMPACT RINEX FORMAT" in raw[:200]:
        try:
            import hatanaka

            with _py_warnings.catch_warnings(record=True) as caught:
                _py_warnings.simplefilter("always")
                raw = hatanaka.decompress(raw)
        except Exception as exc:  # hatanaka raises assorted errors on bad input
            raise InputFileError(p, f"cannot decompress (Hatanaka/compress): {exc}") from None
        warnings.extend(_hatanaka_warning(str(w.message)) for w in caught)
        if isinstance(raw, str):
            raw = raw.encode("ascii", errors="replace")
    if raw.isspace():
        raise InputFileError(p, "file is empty")
    return raw
