"""Decision ids: unique across robots, and sorted by time as plain strings.

An id is 128 bits written as 26 Crockford base32 characters (the ULID
alphabet): a 48-bit millisecond timestamp, a 32-bit counter that orders the
ids made within one millisecond, and 48 random bits drawn once per generator
(from :func:`os.urandom`) that keep two robots' ids apart.

Examples
--------
>>> ids = DecisionIds(node=0x0123456789AB)
>>> first, second = ids.next(1.0), ids.next(1.0)
>>> first < second, len(first)
(True, 26)
>>> id_time(first)
1.0
"""

from __future__ import annotations

import os

from ..errors import InvalidArgumentError

__all__ = ["DecisionIds", "id_time"]

_ALPHABET = "0123456789ABCDEFGHJKMNPQRSTVWXYZ"
_VALUES = {c: i for i, c in enumerate(_ALPHABET)}
_LENGTH = 26
_NODE_BITS = 48
_COUNTER_BITS = 32


#: Every pair of characters, by the 10 bits they encode.
_PAIRS = tuple(high + low for high in _ALPHABET for low in _ALPHABET)
_SHIFTS = tuple(range(10 * (_LENGTH // 2 - 1), -1, -10))


def _encode(value: int) -> str:
    pairs = _PAIRS
    return "".join([pairs[(value >> shift) & 1023] for shift in _SHIFTS])


def _decode(text: str) -> int:
    if not isinstance(text, str) or len(text) != _LENGTH or text[0] not in "01234567":
        raise InvalidArgumentError(f"{text!r} is not a decision id (26 base32 characters)")
    value = 0
    for char in text:
        digit = _VALUES.get(char)
        if digit is None:
            raise InvalidArgumentError(f"{text!r} is not a decision id (bad character {char!r})")
        value = (value << 5) | digit
    return value


def _parts(text: str) -> tuple[int, int]:
    value = _decode(text)
    return value >> (_NODE_BITS + _COUNTER_BITS), (value >> _NODE_BITS) & (2**_COUNTER_BITS - 1)


def id_time(decision_id: str) -> float:
    """The time, in seconds since the epoch (millisecond resolution), an id was made."""
    return _parts(decision_id)[0] / 1000.0


class DecisionIds:
    """Makes decision ids that increase strictly, even within one millisecond.

    Parameters
    ----------
    after : str or None
        The last id of the store being resumed: new ids sort after it even if
        the clock has gone back.
    node : int or None
        The 48 bits that tell generators apart; random by default.
    """

    def __init__(self, after: str | None = None, node: int | None = None) -> None:
        self._node = int.from_bytes(os.urandom(6), "big") if node is None else node
        if not 0 <= self._node < 2**_NODE_BITS:
            raise InvalidArgumentError(f"node must be a 48-bit number, got {node!r}")
        self._ms, self._counter = (-1, 0) if after is None else _parts(after)

    def next(self, seconds: float) -> str:
        """A new id for a decision made at ``seconds`` since the epoch."""
        ms = max(int(seconds * 1000.0), 0)
        if ms > self._ms:
            self._ms, self._counter = ms, 0
        else:
            self._counter += 1
            if self._counter >= 2**_COUNTER_BITS:
                self._ms, self._counter = self._ms + 1, 0
        if self._ms >= 2**48:
            raise InvalidArgumentError(f"time {seconds!r} is past what a decision id can hold")
        value = (self._ms << (_NODE_BITS + _COUNTER_BITS)) | (self._counter << _NODE_BITS)
        return _encode(value | self._node)
