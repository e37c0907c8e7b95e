"""The Sota wire protocol: framing, CRC, resynchronisation, argument checks, documentation."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit.adapters.sota.protocol import (
    MAX_FRAME_BYTES,
    ErrorCode,
    Frame,
    FrameDecoder,
    crc32,
    parse_color,
    parse_fields,
    parse_keyframe,
    parse_pose,
)
from speechbandit.errors import RequestRejectedError

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sota-protocol.md"

tokens = st.text(
    st.characters(min_codepoint=0x21, max_codepoint=0x7E, exclude_characters="$*"),
    min_size=1,
    max_size=12,
)
frames = st.builds(
    Frame,
    st.integers(0, 65535),
    st.from_regex(r"[A-Z]{1,16}", fullmatch=True),
    st.lists(tokens, max_size=8).map(tuple),
)


def test_crc_is_crc32_ieee() -> None:
    """The CRC is CRC-32/IEEE: the standard check value for "123456789"."""
    assert crc32(b"123456789") == 0xCBF43926


def test_frame_layout_is_as_documented() -> None:
    """A frame is $, the body, *, eight lowercase hex digits of the body's CRC, newline."""
    data = Frame(42, "POSE", ("500", "HEAD_Y=300")).encode()
    assert (
        data
        == b"$42 POSE 500 HEAD_Y=300*" + f"{crc32(b'42 POSE 500 HEAD_Y=300'):08x}".encode() + b"\n"
    )


@given(frames)
def test_frames_round_trip(frame: Frame) -> None:
    """Every frame decodes to itself, also split into single bytes and with CRLF endings."""
    data = frame.encode()
    assert FrameDecoder().feed(data) == [frame]
    decoder = FrameDecoder()
    decoded = [f for byte in data for f in decoder.feed(bytes([byte]))]
    assert decoded == [frame]
    assert FrameDecoder().feed(data[:-1] + b"\r\n") == [frame]


@given(frames, st.binary(max_size=200))
def test_decoder_resynchronises_after_garbage(frame: Frame, garbage: bytes) -> None:
    """Whatever garbage precedes it, with or without a newline, the next frame decodes."""
    assert FrameDecoder().feed(garbage + b"\n" + frame.encode())[-1:] == [frame]
    glued = garbage.replace(b"\n", b"")
    assert FrameDecoder().feed(glued + frame.encode()) == [frame]


@given(frames, st.data())
def test_corrupted_frames_are_rejected(frame: Frame, data: st.DataObject) -> None:
    """Changing any one byte of a frame (other than its newline) makes the decoder drop it."""
    raw = bytearray(frame.encode())
    position = data.draw(st.integers(0, len(raw) - 2))
    replacement = data.draw(st.integers(0, 255).filter(lambda b: b != raw[position]))
    raw[position] = replacement
    decoder = FrameDecoder()
    assert decoder.feed(bytes(raw) + b"\n") == []
    assert decoder.rejected >= 1


def test_decoder_bounds_its_buffer_on_endless_noise() -> None:
    """A stream without newlines never grows the buffer past the frame limit."""
    decoder = FrameDecoder()
    for _ in range(50):
        assert decoder.feed(b"x" * 100) == []
    assert len(decoder._buffer) <= MAX_FRAME_BYTES
    assert decoder.rejected >= 1
    assert decoder.feed(b"\n" + Frame(1, "PING").encode()) == [Frame(1, "PING")]


@pytest.mark.parametrize(
    "line",
    [
        b"$1 PING\n",  # no CRC
        b"$1 PING*zzzzzzzz\n",  # CRC not hex
        b"$1 PING*0000000\n",  # CRC too short
        b"$1 PING*00000000\n",  # CRC wrong
        b"$1 PING*5B78B6E7\n",  # CRC in capitals
        b"1 PING*5b78b6e7\n",  # no start marker
    ],
)
def test_malformed_lines_are_dropped(line: bytes) -> None:
    """Lines without a valid start, CRC mark or CRC are dropped and counted."""
    decoder = FrameDecoder()
    assert decoder.feed(line) == []
    assert decoder.rejected == 1


@pytest.mark.parametrize(
    "body", [b"70000 PING", b"01 PING", b"1 ping", b"1", b"-1 PING", b"1  PING"]
)
def test_bodies_with_a_bad_seq_or_verb_are_dropped(body: bytes) -> None:
    """A frame with a valid CRC but a bad sequence number, verb or spacing is dropped."""
    decoder = FrameDecoder()
    assert decoder.feed(b"$" + body + b"*" + f"{crc32(body):08x}".encode() + b"\n") == []
    assert decoder.rejected == 1


@pytest.mark.parametrize(
    ("seq", "verb", "args"),
    [
        (-1, "PING", ()),
        (65536, "PING", ()),
        (1, "ping", ()),
        (1, "PING", ("a b",)),
        (1, "PING", ("$",)),
        (1, "PING", ("",)),
        (1, "PING", ("é",)),
        (True, "PING", ()),
    ],
)
def test_invalid_frames_cannot_be_built(seq: int, verb: str, args: tuple[str, ...]) -> None:
    """Frame rejects sequence numbers, verbs and arguments the framing cannot carry."""
    with pytest.raises(ValueError):
        Frame(seq, verb, args)


def test_oversized_frames_are_refused() -> None:
    """A frame longer than the limit cannot be encoded."""
    with pytest.raises(ValueError, match="exceeds"):
        Frame(1, "PLAY", ("x" * MAX_FRAME_BYTES,)).encode()


def test_error_replies_carry_code_and_message() -> None:
    """ERR replies keep their code and their message, with reserved characters replaced."""
    reply = Frame.err(3, ErrorCode.OUT_OF_RANGE, "HEAD_P=90 is * too $ far")
    assert reply.error() == (3, "HEAD_P=90 is ? too ? far")
    assert FrameDecoder().feed(reply.encode())[0].error() == (3, "HEAD_P=90 is ? too ? far")
    with pytest.raises(ValueError):
        Frame.ok(3).error()


def test_fields_parse() -> None:
    """OK fields are KEY=value; anything else is an error."""
    assert parse_fields(["A=1", "B=x=y"]) == {"A": "1", "B": "x=y"}
    with pytest.raises(ValueError):
        parse_fields(["novalue"])


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["500"], ErrorCode.MALFORMED),
        (["x", "HEAD_Y=0"], ErrorCode.MALFORMED),
        (["500", "NECK=0"], ErrorCode.MALFORMED),
        (["500", "HEAD_Y=0", "HEAD_Y=1"], ErrorCode.MALFORMED),
        (["500", "HEAD_Y=1.5"], ErrorCode.MALFORMED),
        (["10001", "HEAD_Y=0"], ErrorCode.OUT_OF_RANGE),
        (["500", "HEAD_P=51"], ErrorCode.OUT_OF_RANGE),
        (["500", "BODY_Y=-611"], ErrorCode.OUT_OF_RANGE),
    ],
)
def test_bridge_side_pose_checks(args: list[str], code: ErrorCode) -> None:
    """The bridge's POSE parser answers each bad argument with the documented code."""
    with pytest.raises(RequestRejectedError) as caught:
        parse_pose(args)
    assert caught.value.code == code


def test_bridge_side_parsers_accept_valid_input() -> None:
    """Valid POSE, keyframe and colour arguments parse to numbers."""
    assert parse_pose(["0", "HEAD_P=-270", "HEAD_R=300"]) == (0, {"HEAD_P": -270, "HEAD_R": 300})
    assert parse_keyframe("300:HEAD_Y=10,BODY_Y=-5") == (300, {"HEAD_Y": 10, "BODY_Y": -5})
    assert parse_color("0,128,255") == (0, 128, 255)
    for bad in ("1,2", "1,2,256", "a,b,c"):
        with pytest.raises(RequestRejectedError):
            parse_color(bad)
    with pytest.raises(RequestRejectedError):
        parse_keyframe("300")


def test_documented_error_codes_match() -> None:
    """docs/sota-protocol.md lists exactly the ErrorCode values, by number and name."""
    text = DOCS.read_text(encoding="utf-8")
    table = text[text.index("| code | name | meaning |") :].split("\n\n")[0]
    rows = re.findall(r"^\| (\d+) \| `([A-Z_]+)` \|", table, re.M)
    assert {(int(n), name) for n, name in rows} == {(c.value, c.name) for c in ErrorCode}


def test_documented_example_frames_are_valid() -> None:
    """Every example frame in docs/sota-protocol.md has a correct CRC."""
    examples = re.findall(r"^(\$[^\n`]*\*[0-9a-f]{8})$", DOCS.read_text(encoding="utf-8"), re.M)
    assert len(examples) >= 10
    for example in examples:
        assert FrameDecoder().feed(example.encode() + b"\n"), example
