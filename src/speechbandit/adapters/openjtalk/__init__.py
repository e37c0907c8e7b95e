"""Japanese speech offline: :class:`OpenJTalkTTS` (extra ``ja``, pyopenjtalk-plus).

See docs/adapters-tts.md and docs/perception.md.
"""

from .synthesizer import OpenJTalkTTS, has_kanji, openjtalk_installed

__all__ = ["OpenJTalkTTS", "has_kanji", "openjtalk_installed"]
