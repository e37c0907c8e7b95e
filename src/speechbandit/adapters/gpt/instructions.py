"""Verbosity instructions: the sentence added to the prompt on every turn.

The field study's texts (English) are the default; a Japanese pair is built
in, and any other table can be given.

Examples
--------
>>> from speechbandit import SpeechArm
>>> from speechbandit.adapters.gpt import VerbosityInstructions
>>> VerbosityInstructions().for_arm(SpeechArm("slow", "concise"))
'Respond in short, concise sentences. Focus on the key points and avoid unnecessary elaboration.'
>>> VerbosityInstructions(language="ja")["detailed"]
'より長く詳しい文章で答えてください。具体的な例や補足の説明も加えてください。'
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any, Final

from ...errors import InvalidArgumentError, UnknownNameError

__all__ = ["STUDY_INSTRUCTIONS", "VerbosityInstructions"]

#: The study's instructions (paper, Table 2), by language.
STUDY_INSTRUCTIONS: Final[Mapping[str, Mapping[str, str]]] = {
    "en": {
        "concise": (
            "Respond in short, concise sentences. "
            "Focus on the key points and avoid unnecessary elaboration."
        ),
        "detailed": (
            "Respond in longer, more detailed prose. "
            "Include concrete examples and supplementary explanations."
        ),
    },
    "ja": {
        "concise": "短く簡潔な文で答えてください。要点に絞り、不要な説明は省いてください。",
        "detailed": "より長く詳しい文章で答えてください。具体的な例や補足の説明も加えてください。",
    },
}


class VerbosityInstructions(Mapping[str, str]):
    """The prompt instruction for each verbosity level of the arms.

    Parameters
    ----------
    texts : mapping of str to str, optional
        Verbosity level (an arm's ``verbosity``) to instruction. Defaults to
        the built-in pair for ``language``.
    language : str, default "en"
        Which built-in pair (``"en"``, the study's texts, or ``"ja"``); with
        ``texts`` it only labels them.
    """

    __slots__ = ("_texts", "language")

    def __init__(self, texts: Mapping[str, str] | None = None, *, language: str = "en") -> None:
        if not isinstance(language, str) or not language.strip():
            raise InvalidArgumentError(f"language must be a language code, got {language!r}")
        if texts is None:
            if language not in STUDY_INSTRUCTIONS:
                raise InvalidArgumentError(
                    f"no built-in verbosity instructions for language {language!r} (there are "
                    f"{', '.join(STUDY_INSTRUCTIONS)}); pass texts"
                )
            texts = STUDY_INSTRUCTIONS[language]
        if not isinstance(texts, Mapping) or not texts:
            raise InvalidArgumentError(
                f"texts must be a non-empty mapping of verbosity to instruction, got {texts!r}"
            )
        checked: dict[str, str] = {}
        for level, text in texts.items():
            if not isinstance(level, str) or not level.strip():
                raise InvalidArgumentError(
                    f"a verbosity level must be a non-empty string, got {level!r}"
                )
            if not isinstance(text, str) or not text.strip():
                raise InvalidArgumentError(
                    f"the instruction for {level!r} must be a non-empty string"
                )
            checked[level] = text
        self._texts = checked
        self.language = language

    def __getitem__(self, level: str) -> str:
        try:
            return self._texts[level]
        except (KeyError, TypeError):
            raise UnknownNameError(
                f"no instruction for verbosity {level!r}; the levels are {', '.join(self._texts)}"
            ) from None

    def __contains__(self, level: object) -> bool:
        return level in self._texts

    def get(self, level: str, default: Any = None) -> Any:
        """The instruction for ``level``, or ``default`` if it has none."""
        return self._texts.get(level, default)

    def __iter__(self) -> Iterator[str]:
        return iter(self._texts)

    def __len__(self) -> int:
        return len(self._texts)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, VerbosityInstructions):
            return (self._texts, self.language) == (other._texts, other.language)
        return NotImplemented

    def __hash__(self) -> int:
        return hash((tuple(self._texts.items()), self.language))

    def __repr__(self) -> str:
        return f"VerbosityInstructions({self._texts!r}, language={self.language!r})"

    def for_arm(self, arm: Any) -> str:
        """The instruction for an arm (anything with a ``verbosity``) or a level."""
        if isinstance(arm, str):
            return self[arm]
        level = getattr(arm, "verbosity", None)
        if not isinstance(level, str):
            raise UnknownNameError(f"{arm!r} has no verbosity level: it is not a SpeechArm")
        return self[level]
