"""Adapters: one rule for numbers, one base for closing, and replies read strictly."""

from __future__ import annotations

from collections.abc import Iterator
from fractions import Fraction

import numpy as np
import pytest

from speechbandit.adapters.espeak import EspeakTTS
from speechbandit.adapters.gpt import OpenAIResponder
from speechbandit.adapters.sota import SotaDriver, SotaEmulator, gestures_for
from speechbandit.adapters.sota.axes import check_angles, check_duration, check_level
from speechbandit.closable import Closable
from speechbandit.errors import ClosedError, InvalidArgumentError, ProtocolError

FAST = {"timeout": 0.5, "reconnect_delay": 0.05, "max_reconnect_delay": 0.1}


@pytest.fixture
def robot() -> Iterator[SotaEmulator]:
    with SotaEmulator.on_pty() as emulator:
        yield emulator


def test_a_state_reply_with_impossible_angles_is_a_protocol_error(robot: SotaEmulator) -> None:
    """A bridge reporting 1e25 degrees (or a colour of 300) is not believed."""
    with SotaDriver.open(robot.port, **FAST) as sota:
        assert sota.state() is not None
        robot._state.pose["HEAD_Y"] = 1e25  # a broken bridge
        with pytest.raises(ProtocolError, match="HEAD_Y"):
            sota.state()
        robot._state.pose["HEAD_Y"] = 0.0
        robot._state.left_eye = (300, 0, 0)
        with pytest.raises(ProtocolError, match="colour"):
            sota.state()


def test_numbers_follow_one_rule_numpy_and_fractions_included() -> None:
    """numpy scalars and Fractions are numbers, bools never, in every adapter check."""
    assert check_angles({"HEAD_Y": np.float32(10.0)}) == {"HEAD_Y": 100}
    assert check_angles({"HEAD_Y": Fraction(1, 2)}) == {"HEAD_Y": 5}
    assert check_duration(np.int64(400)) == 400
    assert check_level("mouth", np.uint8(255)) == 255
    assert gestures_for("hello", limit=np.int64(1)) == ["wave"]
    for bad in (True, 10**400, float("nan"), "3"):
        with pytest.raises(InvalidArgumentError):
            check_duration(bad)
    with pytest.raises(InvalidArgumentError, match="HEAD_Y"):
        check_angles({"HEAD_Y": 10**400})
    assert EspeakTTS(words_per_minute=np.int64(160)).words_per_minute == 160
    for options in ({"words_per_minute": True}, {"timeout": 10**400}, {"timeout": 0}):
        with pytest.raises(InvalidArgumentError):
            EspeakTTS(**options)  # type: ignore[arg-type]


def test_driver_options_take_numpy_counts(robot: SotaEmulator) -> None:
    """retries and baudrate accept any whole number, and refuse bools and overflows."""
    with SotaDriver.open(robot.port, retries=np.int64(1), baudrate=np.int32(9600), **FAST):
        pass
    for options in ({"retries": True}, {"retries": 101}, {"baudrate": 10**400}):
        with pytest.raises(InvalidArgumentError):
            SotaDriver.open(robot.port, **{**FAST, **options})  # type: ignore[arg-type]


def test_closed_adapters_raise_closed_errors_not_value_errors(robot: SotaEmulator) -> None:
    """A call after close() is a ClosedError naming the component, never a ValueError."""
    sota = SotaDriver.open(robot.port, **FAST)
    sota.close()
    with pytest.raises(ClosedError) as closed:
        sota.ping()
    assert closed.value.component == "sota"
    assert not isinstance(closed.value, ValueError)
    responder = OpenAIResponder(model="m", base_url="http://127.0.0.1:9/v1", api_key="k")
    responder.close()
    responder.close()
    with pytest.raises(ClosedError) as refused:
        responder.respond([], "hello", verbosity="concise")
    assert refused.value.component == "responder" and not isinstance(refused.value, ValueError)


@pytest.mark.parametrize("cls", [SotaDriver, SotaEmulator, EspeakTTS, OpenAIResponder])
def test_adapters_close_through_one_base(cls: type) -> None:
    """Every adapter that holds a resource gets with-statement support from Closable."""
    assert issubclass(cls, Closable)
    assert "__enter__" not in vars(cls) and "__exit__" not in vars(cls)
