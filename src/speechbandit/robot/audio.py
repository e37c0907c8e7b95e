"""Where the robot's synthesized speech goes: WAV files, or a player command.

An :class:`AudioSink` receives every :class:`~speechbandit.adapters.speech.Audio`
the loop synthesizes. :class:`WavDirectory` writes one WAV file per robot turn
(the demo's default: nothing comes out of the speakers); :class:`CommandPlayer`
pipes each WAV file to a player such as ``aplay -q`` and waits until it is said.

Examples
--------
>>> import tempfile
>>> from speechbandit.adapters.speech import Audio
>>> sink = WavDirectory(tempfile.mkdtemp())
>>> path = sink.play(Audio.from_pcm(b"\\x00\\x00" * 160, sample_rate=16000), name="enc-01")
>>> path.name, path.stat().st_size > 44
('enc-01.wav', True)
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, runtime_checkable

from ..adapters.speech import Audio
from ..checks import number
from ..errors import AdapterError, InvalidArgumentError, _renamed

__all__ = ["AudioSink", "CommandPlayer", "WavDirectory"]

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,120}")


@runtime_checkable
class AudioSink(Protocol):
    """Receives the speech of each robot turn (``name`` is unique per turn)."""

    def play(self, audio: Audio, *, name: str) -> Path | None:
        """Output ``audio``; returns the file written, if any."""
        ...


def _check_name(name: object) -> str:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InvalidArgumentError(f"an audio name must be a plain file name, got {name!r}")
    return name


class WavDirectory:
    """Writes each turn's speech to ``<directory>/<name>.wav``.

    Parameters
    ----------
    directory : str or path
        Created if missing.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)

    def __repr__(self) -> str:
        return f"WavDirectory({str(self.directory)!r})"

    def play(self, audio: Audio, *, name: str) -> Path:
        """Write ``audio`` as ``<name>.wav``; :class:`AdapterError` if it cannot."""
        path = self.directory / f"{_check_name(name)}.wav"
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            path.write_bytes(audio.wav)
        except OSError as exc:
            raise AdapterError(f"cannot write {path}: {exc}", component="audio") from exc
        return path


class CommandPlayer:
    """Plays each turn's speech by piping its WAV file to a command, and waits for it.

    Parameters
    ----------
    command : sequence of str, default ``("aplay", "-q", "-")``
        The player, reading a WAV file on standard input (``("play", "-q", "-t", "wav", "-")``
        is sox's).
    timeout : float
        Seconds added to the audio's duration before the player is stopped.
    """

    def __init__(
        self, command: Sequence[str] = ("aplay", "-q", "-"), *, timeout: float = 5.0
    ) -> None:
        if (
            isinstance(command, str)
            or not command
            or not all(isinstance(part, str) and part for part in command)
        ):
            raise InvalidArgumentError(
                f"command must be a non-empty list of strings, got {command!r}"
            )
        self.command = tuple(command)
        self.timeout = float(number(low=0, low_open=True, high=3600)("timeout", timeout))

    def __repr__(self) -> str:
        return f"CommandPlayer({list(self.command)!r})"

    def play(self, audio: Audio, *, name: str) -> None:
        """Play ``audio``; :class:`AdapterError` if the player is missing or fails."""
        _check_name(name)
        program = shutil.which(self.command[0])
        if program is None:
            raise AdapterError(
                f"the audio player {self.command[0]!r} is not installed", component="audio"
            )
        try:
            done = subprocess.run(
                [program, *self.command[1:]],
                input=audio.wav,
                capture_output=True,
                timeout=audio.duration + self.timeout,
                check=False,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise AdapterError(f"{self.command[0]} failed: {exc}", component="audio") from exc
        if done.returncode != 0:
            message = done.stderr.decode("utf-8", "replace").strip()
            raise AdapterError(
                f"{self.command[0]} exited with status {done.returncode}: {message}",
                component="audio",
            )


__getattr__ = _renamed(__name__, "AudioPlaybackError")
