"""The :class:`Responder` interface: a reply to a visitor, at a verbosity."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final, Literal, Protocol, runtime_checkable

from ..._deprecated import renamed_names
from ...errors import InvalidArgumentError

__all__ = ["CHAT_ROLES", "Responder", "ChatRole", "ChatTurn", "check_history", "check_user_text"]

#: Who spoke a turn: the visitor (``"user"``) or the robot (``"assistant"``).
ChatRole = Literal["user", "assistant"]
CHAT_ROLES: Final = ("user", "assistant")
#: One turn of a conversation: who spoke, and what they said.
ChatTurn = tuple[ChatRole, str]


@runtime_checkable
class Responder(Protocol):
    """Answers a visitor, as concisely or in as much detail as the arm asks.

    Implementations are context managers whose :meth:`close` releases the
    client; after it, :meth:`respond` raises ``ClosedError``.
    """

    def respond(self, history: Sequence[ChatTurn], user_text: str, *, verbosity: str) -> str:
        """The robot's reply to ``user_text`` after ``history`` (oldest turn first).

        ``verbosity`` is an arm's verbosity level (``"concise"`` or ``"detailed"``).
        """
        ...

    def close(self) -> None:
        """Release the backend; calling it twice is harmless."""
        ...


def check_history(history: object) -> tuple[ChatTurn, ...]:
    """``history`` as a tuple of ``(role, text)`` pairs, or :class:`InvalidArgumentError`.

    Examples
    --------
    >>> check_history([("user", "Where is the bookshop?"), ("assistant", "On the 2nd floor.")])
    (('user', 'Where is the bookshop?'), ('assistant', 'On the 2nd floor.'))
    >>> check_history([("robot", "Hello")])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    speechbandit...InvalidArgumentError: history turn 0: role must be 'user' or ..., got 'robot'
    """
    if isinstance(history, (str, bytes)) or not isinstance(history, Sequence):
        raise InvalidArgumentError(
            f"history must be a sequence of (role, text) pairs, got {type(history).__name__}"
        )
    turns: list[ChatTurn] = []
    for index, turn in enumerate(history):
        if isinstance(turn, (str, bytes)) or not isinstance(turn, Sequence) or len(turn) != 2:
            raise InvalidArgumentError(f"history turn {index} is not a (role, text) pair: {turn!r}")
        role, text = turn
        if role not in CHAT_ROLES:
            raise InvalidArgumentError(
                f"history turn {index}: role must be 'user' or 'assistant', got {role!r}"
            )
        if not isinstance(text, str) or not text.strip():
            raise InvalidArgumentError(f"history turn {index}: text must be a non-empty string")
        turns.append(("user" if role == "user" else "assistant", text))
    return tuple(turns)


def check_user_text(user_text: object) -> str:
    """``user_text`` if it is a non-empty string, else :class:`InvalidArgumentError`."""
    if not isinstance(user_text, str):
        raise InvalidArgumentError(f"user_text must be a string, got {type(user_text).__name__}")
    if not user_text.strip():
        raise InvalidArgumentError("user_text is empty: the visitor said nothing to answer")
    return user_text


__getattr__ = renamed_names(
    __name__, globals(), {"Turn": "ChatTurn", "Role": "ChatRole", "ROLES": "CHAT_ROLES"}
)
