"""ArduinoJson 5.13 parsing a ``Stream``, as the original learning-cube sketches ran it.

The sketches call ``StaticJsonBuffer<N>::parse(Serial)`` (or ``parseObject``). This module
re-implements that parser byte for byte, as a generator that asks for one byte at a time, so
the emulated firmware consumes exactly the bytes the real one does and fails where it fails.
Behaviour relied on (ArduinoJson 5.13.5, ``ArduinoJson.h``; Arduino AVR core 1.8
``Stream.cpp``):

- The reader keeps one current and one look-ahead character; 0 means "none", so a timeout or
  a NUL byte reads as 0, and asking for the current character again after a 0 reads (and
  waits) again. Each byte is read with ``Stream::readBytes(&c, 1)``, that is ``timedRead``,
  which waits up to the stream timeout (1000 ms by default) for it. The reader lives for one
  parse: a character it has read and not consumed is lost when the parse ends.
- ``skipSpacesAndComments`` skips ``' ' '\\t' '\\r' '\\n'`` and ``/* */`` and ``//`` comments.
- A value starting with neither ``[`` nor ``{`` is a string: quoted (``"`` or ``'``, with
  ``\\`` escapes), or unquoted, made of ``0-9 _-z A-Z + - .``; an unquoted string may be empty,
  so a parse of nothing "succeeds" as an empty raw value (which is not an object).
- Strings and nodes are allocated in the buffer (no alignment on AVR); a full buffer fails the
  parse at that point. Sizes on AVR (2-byte pointers and enums, 4-byte numbers): object or
  array 4 bytes, array element 8, object member 10, a string its length plus 1.
- The nesting limit is 10 (``ARDUINOJSON_DEFAULT_NESTING_LIMIT`` in embedded mode).
- Numbers stay raw text until read; ``as<int>()`` on the 16-bit AVR ``int`` is
  ``parseInteger<int>``: optional sign, decimal digits (wrapping at 16 bits), stopping at the
  first other character, ``t`` reads 1; a missing value reads 0.

Values are Python objects: ``dict`` (object), ``list`` (array), :class:`Quoted` and
:class:`Raw` (strings); a failed parse is ``None``.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

__all__ = ["Quoted", "Raw", "JsonBuffer", "StreamReader", "parse", "parse_object", "as_int"]

TIMEOUT = 1.0  # Stream's default timeout [s] (Stream() { _timeout = 1000; })
NESTING_LIMIT = 10
OBJECT_SIZE = ARRAY_SIZE = 4  # [bytes] on AVR
ARRAY_NODE = 8  # next pointer (2) + JsonVariant (2-byte type, 4-byte content)
OBJECT_NODE = 10  # next pointer (2) + key pointer (2) + JsonVariant (6)

Read = Generator[float, int, Any]
"""A parse step: yields the stream timeout [s], is sent the byte read, or -1 on timeout."""


class Quoted(str):
    """A quoted string value."""


class Raw(str):
    """An unquoted value (a number, ``true``, ``null``, or any bare word), kept as text."""


class JsonBuffer:
    """A ``StaticJsonBuffer<capacity>``: only how many bytes are used matters."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.size = 0

    def alloc(self, n: int) -> bool:
        """Take ``n`` bytes; False (nothing taken) when they do not fit."""
        if self.size + n > self.capacity:
            return False
        self.size += n
        return True


class StreamReader:
    """ArduinoJson's reader over ``Serial``: a current and a look-ahead character, 0 for none."""

    def __init__(self, timeout: float = TIMEOUT) -> None:
        self.timeout = timeout
        self._current = 0
        self._next = 0

    def _read(self) -> Read:
        byte = yield self.timeout
        return 0 if byte < 0 else byte

    def current(self) -> Read:
        if not self._current:
            self._current = yield from self._read()
        return self._current

    def next(self) -> Read:
        if not self._next:
            self._next = yield from self._read()
        return self._next

    def move(self) -> None:
        self._current, self._next = self._next, 0


def _skip_spaces_and_comments(r: StreamReader) -> Read:
    while True:
        c = yield from r.current()
        if c in b" \t\r\n":
            r.move()
            continue
        if c != ord("/"):
            return
        nxt = yield from r.next()
        if nxt == ord("*"):
            r.move()
            while True:
                r.move()
                c = yield from r.current()
                if c == 0:
                    return
                if c == ord("*") and (yield from r.next()) == ord("/"):
                    r.move()
                    r.move()
                    break
        elif nxt == ord("/"):
            while True:
                r.move()
                c = yield from r.current()
                if c == 0:
                    return
                if c == ord("\n"):
                    break
        else:
            return


def _eat(r: StreamReader, char: str) -> Read:
    yield from _skip_spaces_and_comments(r)
    if (yield from r.current()) != ord(char):
        return False
    r.move()
    return True


def _bare(c: int) -> bool:
    """``canBeInNonQuotedString``."""
    return (
        ord("0") <= c <= ord("9")
        or ord("_") <= c <= ord("z")
        or ord("A") <= c <= ord("Z")
        or c in b"+-."
    )


_UNESCAPE = {ord('"'): '"', ord("\\"): "\\", ord("b"): "\b", ord("f"): "\f"}
_UNESCAPE.update({ord("n"): "\n", ord("r"): "\r", ord("t"): "\t"})


class _Parser:
    def __init__(self, buffer: JsonBuffer, reader: StreamReader) -> None:
        self.buf = buffer
        self.r = reader
        self.nesting = NESTING_LIMIT

    def string(self) -> Read:
        """``parseString``: the text, or None when the buffer is full."""
        r, chars = self.r, []
        yield from _skip_spaces_and_comments(r)
        c = yield from r.current()
        if c in b"\"'":
            r.move()
            stop = c
            while True:
                c = yield from r.current()
                if c == 0:
                    break
                r.move()
                if c == stop:
                    break
                ch = chr(c)
                if c == ord("\\"):
                    esc = yield from r.current()
                    ch = _UNESCAPE.get(esc, chr(esc))
                    if esc == 0:
                        break
                    r.move()
                if self.buf.alloc(1):  # a char that does not fit is dropped, as in String::append
                    chars.append(ch)
        else:
            while _bare(c):
                r.move()
                if self.buf.alloc(1):
                    chars.append(chr(c))
                c = yield from r.current()
        return "".join(chars) if self.buf.alloc(1) else None  # c_str() needs room for the NUL

    def value(self) -> Read:
        """``parseAnythingTo``: the value, or None on failure."""
        yield from _skip_spaces_and_comments(self.r)
        c = yield from self.r.current()
        if c == ord("["):
            return (yield from self.array())
        if c == ord("{"):
            return (yield from self.object())
        quoted = c in b"\"'"
        text = yield from self.string()
        if text is None:
            return None
        return Quoted(text) if quoted else Raw(text)

    def array(self) -> Read:
        if self.nesting == 0:
            return None
        self.nesting -= 1
        valid = self.buf.alloc(ARRAY_SIZE)
        out: list[Any] = []
        if not (yield from _eat(self.r, "[")):
            return None
        if (yield from _eat(self.r, "]")):
            self.nesting += 1
            return out if valid else None
        while True:
            item = yield from self.value()
            if item is None or not valid or not self.buf.alloc(ARRAY_NODE):
                return None
            out.append(item)
            if (yield from _eat(self.r, "]")):
                self.nesting += 1
                return out
            if not (yield from _eat(self.r, ",")):
                return None

    def object(self) -> Read:
        if self.nesting == 0:
            return None
        self.nesting -= 1
        valid = self.buf.alloc(OBJECT_SIZE)
        out: dict[str, Any] = {}
        if not (yield from _eat(self.r, "{")):
            return None
        if (yield from _eat(self.r, "}")):
            self.nesting += 1
            return out if valid else None
        while True:
            key = yield from self.string()
            if key is None or not (yield from _eat(self.r, ":")):
                return None
            item = yield from self.value()
            if item is None or not valid:
                return None
            if key not in out and not self.buf.alloc(OBJECT_NODE):
                return None
            out[key] = item
            if (yield from _eat(self.r, "}")):
                self.nesting += 1
                return out
            if not (yield from _eat(self.r, ",")):
                return None


def parse(buffer: JsonBuffer, timeout: float = TIMEOUT) -> Read:
    """``buffer.parse(Serial)``: any value (a failure is None)."""
    return (yield from _Parser(buffer, StreamReader(timeout)).value())


def parse_object(buffer: JsonBuffer, timeout: float = TIMEOUT) -> Read:
    """``buffer.parseObject(Serial)``: an object, or None."""
    return (yield from _Parser(buffer, StreamReader(timeout)).object())


def as_int(value: Any) -> int:
    """``as<int>()`` on AVR: 16-bit ``parseInteger`` of a string value, 0 when missing.

    A nested array or object read as a number gives garbage on the board (its pointer's bits
    as a float); the emulation reads 0.
    """
    if not isinstance(value, str) or not value:
        return 0
    if value[0] == "t":
        return 1
    s, neg = value, False
    if s[0] in "+-":
        neg, s = s[0] == "-", s[1:]
    result = 0
    for ch in s:
        if not "0" <= ch <= "9":
            break
        result = (result * 10 + ord(ch) - ord("0")) & 0xFFFF
    if neg:
        result = (~result + 1) & 0xFFFF
    return result - 0x10000 if result >= 0x8000 else result
