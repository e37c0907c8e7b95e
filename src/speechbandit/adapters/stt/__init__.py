"""Speech in: the :class:`Recognizer` protocol, its backends, and :class:`MicrophoneListener`.

- :class:`SphinxRecognizer`: offline English, pocketsphinx's bundled model (extra ``sphinx``),
  dictation or a grammar of expected phrases (:func:`expected_phrases`);
- :class:`GoogleRecognizer`: Google Cloud Speech-to-Text, the field study's (extra ``google``);
- :class:`OpenAIRecognizer`: OpenAI's transcriptions API or a local Whisper-compatible server
  (extra ``openai``);
- :class:`MicrophoneListener`: voice-activity detection cuts a microphone (extra ``audio``)
  or a WAV file into utterances, one :class:`~speechbandit.robot.Utterance` each.

See docs/perception.md.
"""

from .cloud import GOOGLE_LANGUAGE_CODES, GoogleRecognizer, OpenAIRecognizer
from .microphone import SAMPLE_RATE, MicrophoneListener, VoiceActivity
from .recognizer import (
    ASKING_PATTERNS,
    GREETING_PHRASES,
    THANKS_PHRASES,
    RecognitionError,
    RecognitionRejectedError,
    Recognizer,
    RecognizerAuthError,
    RecognizerClosedError,
    RecognizerUnavailableError,
    check_language,
    expected_phrases,
    normalise_phrase,
    pcm16,
    place_names,
)
from .sphinx import SphinxRecognizer

__all__ = [
    "ASKING_PATTERNS",
    "GOOGLE_LANGUAGE_CODES",
    "GREETING_PHRASES",
    "SAMPLE_RATE",
    "THANKS_PHRASES",
    "GoogleRecognizer",
    "MicrophoneListener",
    "OpenAIRecognizer",
    "RecognitionError",
    "RecognitionRejectedError",
    "Recognizer",
    "RecognizerAuthError",
    "RecognizerClosedError",
    "RecognizerUnavailableError",
    "SphinxRecognizer",
    "VoiceActivity",
    "check_language",
    "expected_phrases",
    "normalise_phrase",
    "pcm16",
    "place_names",
]
