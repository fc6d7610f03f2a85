"""Reading a large JSON file one element at a time: a model's transition rows, an episodes file.

``json.loads`` of a 263 MB model file holds the bytes, the decoded text and every row as Python
lists at once, some ten times the file's size. The files users hand us are one big array (the
episodes) or an object with one big array (a model's ``transitions``) beside small values, so
this reader walks the top level itself and hands out the big array's elements one at a time,
each decoded by the standard library's C scanner (``json.JSONDecoder.raw_decode``) from a
buffer of about a megabyte. Memory is then the buffer plus whatever the caller keeps of each
element.

Errors are those of :func:`bellmanrl.textfiles.parse_json`, each one line naming the file: not
UTF-8, binary, invalid JSON (with its line), nesting too deep, a number too long to read.
"""

from __future__ import annotations

import codecs
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from bellmanrl.errors import BellmanRLError, ModelFileError
from bellmanrl.textfiles import check_text_head

__all__ = ["JsonStream", "iter_json_array"]

CHUNK = 1 << 20
_DECODER = json.JSONDecoder()
_SPACE = " \t\n\r"


class JsonStream:
    """An open JSON file read from the front: values, punctuation, and the elements of an array.

    Parameters
    ----------
    path
        The file, named in every error.
    error
        The :class:`~bellmanrl.errors.BellmanRLError` subclass to raise.
    """

    def __init__(self, path: str | Path, error: type[BellmanRLError] = ModelFileError):
        self.path = Path(path)
        self.error = error
        if self.path.is_dir():
            raise error(f"{self.path}: is a folder, not a file")
        try:
            self._fh = open(self.path, "rb")
        except FileNotFoundError:
            raise error(f"{self.path}: no such file") from None
        except OSError as exc:
            raise error(f"{self.path}: cannot read: {exc.strerror or exc}") from None
        self._decoder = codecs.getincrementaldecoder("utf-8")()
        self._buf = ""
        self._pos = 0
        self._eof = False
        self._bytes_read = 0
        self._lines_before = 0  # newlines in the text already dropped from the buffer
        head = self._fh.read(CHUNK)
        check_text_head(head, self.path, error)
        self._feed(head)
        while not self._buf and self._more():  # a character may span reads
            pass
        self._buf = self._buf.removeprefix("\ufeff")

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> "JsonStream":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -------------------------------------------------------------- the buffer
    def _feed(self, raw: bytes) -> None:
        try:
            text = self._decoder.decode(raw, final=not raw)
        except UnicodeDecodeError as exc:
            at = self._bytes_read + exc.start
            raise self.error(f"{self.path}: not UTF-8 text (byte {at}: {raw[exc.start:exc.start + 1]!r}); "
                             "save it as UTF-8") from None
        self._bytes_read += len(raw)
        if not raw:
            self._eof = True
        if self._pos > CHUNK:  # drop what has been read
            self._lines_before += self._buf.count("\n", 0, self._pos)
            self._buf = self._buf[self._pos:]
            self._pos = 0
        self._buf += text

    def _more(self, size: int = CHUNK) -> bool:
        """Read ``size`` more bytes into the buffer; False at the end of the file."""
        if self._eof:
            return False
        self._feed(self._fh.read(size))
        return True

    def _skip_space(self) -> None:
        while True:
            buf, n = self._buf, len(self._buf)
            while self._pos < n and buf[self._pos] in _SPACE:
                self._pos += 1
            if self._pos < n or not self._more():
                return

    def _line(self, pos: int) -> int:
        return self._lines_before + self._buf.count("\n", 0, pos) + 1

    def _invalid(self, what: str, pos: int | None = None) -> BellmanRLError:
        return self.error(f"{self.path}: not valid JSON: line {self._line(self._pos if pos is None else pos)}: {what}")

    # -------------------------------------------------------------- reading
    def peek(self) -> str:
        """The next character that is not white space ('' at the end of the file)."""
        self._skip_space()
        return self._buf[self._pos] if self._pos < len(self._buf) else ""

    def expect(self, chars: str) -> str:
        """Consume one of ``chars`` (after white space) and return it."""
        c = self.peek()
        if not c or c not in chars:
            found = repr(c) if c else "the end of the file"
            raise self._invalid(f"expected {' or '.join(repr(x) for x in chars)}, found {found}")
        self._pos += 1
        return c

    def value(self) -> Any:
        """Decode the next JSON value, reading more of the file until the whole value is in the buffer."""
        self._skip_space()
        size = CHUNK
        while True:
            try:
                obj, end = _DECODER.raw_decode(self._buf, self._pos)
            except json.JSONDecodeError as exc:
                # Ran out of text (the value goes on past the buffer): read more and try again.
                near_end = exc.pos >= len(self._buf) - 16 or exc.msg.startswith("Unterminated string")
                if near_end and self._more(size):
                    size *= 2
                    continue
                raise self._invalid(f"{exc.msg}", exc.pos) from None
            except RecursionError:
                raise self.error(f"{self.path}: JSON nested too deeply to read") from None
            except ValueError as exc:  # an integer of more than 4300 digits
                raise self.error(f"{self.path}: not valid JSON: {str(exc).split(';')[0]}") from None
            if end == len(self._buf) and self._more(size):  # a number may go on in the next chunk
                size *= 2
                continue
            self._pos = end
            return obj

    def key(self) -> str:
        """An object's next key and its colon."""
        k = self.value() if self.peek() == '"' else None
        if not isinstance(k, str):
            raise self._invalid("expected a key in double quotes")
        self.expect(":")
        return k

    def elements(self) -> Iterator[Any]:
        """The elements of the array that starts here, one at a time (its ``[`` and ``]`` consumed)."""
        self.expect("[")
        if self.peek() == "]":
            self._pos += 1
            return
        while True:
            yield self.value()
            if self.expect(",]") == "]":
                return

    def end(self) -> None:
        """Nothing but white space may follow the top-level value."""
        if self.peek():
            raise self._invalid("extra data after the top-level value")


def iter_json_array(path: str | Path, error: type[BellmanRLError] = ModelFileError,
                    expected: str = "a list") -> Iterator[Any]:
    """The elements of a file holding one top-level JSON array, one at a time.

    A file whose top level is not an array raises ``error``: ``expected`` (what the array
    holds, e.g. ``"a list of episodes"``) and what the file holds instead.
    """
    with JsonStream(path, error) as js:
        if not js.peek():
            raise error(f"{path}: not valid JSON: the file is empty")
        if js.peek() != "[":
            raise error(f"{path}: expected {expected}, got {type(js.value()).__name__}")
        yield from js.elements()
        js.end()
