"""FleetPolicy on its own: the fold in stream order, the tail, the stored form, hostile entries."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, ColdStart, InvalidArgumentError, ThompsonSampling
from speechbandit.errors import InvalidDataError, StateFormatError
from speechbandit.fleet import FleetPolicy, fleet_policy
from speechbandit.fleet.events import FleetEvent, decode, encode
from speechbandit.policies import policy_from_dict

NAMES = [arm.name for arm in SPEECH_ARMS]


class Stream:
    """An in-memory stand-in for the Redis stream: ids in order, entries as Redis returns them."""

    def __init__(self) -> None:
        self.entries: list[tuple[str, dict[bytes, bytes]]] = []

    def add(self, fields: dict[str, str]) -> str:
        entry_id = f"{len(self.entries) + 1}-0"
        self.entries.append((entry_id, {k.encode(): v.encode() for k, v in fields.items()}))
        return entry_id

    def publish(self, policy: FleetPolicy) -> None:
        for event in policy.unpublished():
            self.add(encode(event))

    def after(self, position: str) -> list[tuple[str, dict[bytes, bytes]]]:
        done = int(position.split("-")[0])
        return self.entries[done:]


def robot(name: str, seed: int, forgetting: float = 0.9) -> FleetPolicy:
    return FleetPolicy(
        ThompsonSampling(SPEECH_ARMS, forgetting=forgetting, seed=seed), robot_id=name
    )


def fold(stream: Stream, forgetting: float = 0.9) -> dict[str, object]:
    """What a fresh policy reaches applying each reward on the stream once, in order."""
    policy = ThompsonSampling(SPEECH_ARMS, forgetting=forgetting, seed=0)
    seen: set[tuple[str, int]] = set()
    for _, fields in stream.entries:
        event = decode(fields, NAMES)
        if event.kind == "reward" and event.key not in seen:
            seen.add(event.key)
            assert event.value is not None
            policy.update(event.arm, event.value, timestamp=event.time)
    return dict(policy.posteriors())


rewards = st.lists(
    st.tuples(st.integers(0, 2), st.sampled_from(NAMES), st.sampled_from([0.0, 1.0, 0.5])),
    max_size=40,
)


@settings(max_examples=40)
@given(rewards, st.lists(st.integers(0, 2), max_size=40))
def test_robots_that_read_the_same_stream_hold_the_same_posterior(
    plays: list[tuple[int, str, float]], syncs: list[int]
) -> None:
    """Whatever the interleaving of learning and syncing, caught-up robots hold the fold."""
    robots = [robot(f"r{i}", seed=i) for i in range(3)]
    stream = Stream()
    for step, (who, arm, value) in enumerate(plays):
        robots[who].update(arm, value, timestamp=float(step))
        if syncs and syncs[step % len(syncs)] == who:
            stream.publish(robots[who])
            robots[who].apply(stream.after(robots[who].position))
    for member in robots:  # heal: everyone publishes what is left, then everyone reads
        stream.publish(member)
    for member in robots:
        member.apply(stream.after(member.position))
    expected = fold(stream)
    for member in robots:
        assert member.unpublished() == []
        assert member.posteriors() == expected
        assert member.fleet_posteriors() == expected


def test_live_posterior_is_the_fold_plus_the_robots_own_tail() -> None:
    """Another robot's reward landing before ours rebuilds the live posterior in stream order."""
    a, b = robot("a", 1), robot("b", 2)
    stream = Stream()
    a.update("ND", 1.0, timestamp=1.0)
    b.update("ND", 0.0, timestamp=2.0)
    stream.publish(b)  # b's reward reaches the stream first
    a.apply(stream.after(a.position))
    expected = ThompsonSampling(SPEECH_ARMS, forgetting=0.9, seed=0)
    expected.update("ND", 0.0, timestamp=2.0)
    assert a.fleet_posteriors() == expected.posteriors()
    expected.update("ND", 1.0, timestamp=1.0)
    assert a.posteriors() == expected.posteriors()
    assert [e.arm for e in a.unpublished()] == ["ND"]


def test_a_reward_on_the_stream_twice_is_applied_once() -> None:
    """Re-sent entries (same robot identity and sequence number) change nothing the second time."""
    a, b = robot("a", 1), robot("b", 2)
    stream = Stream()
    a.update("SC", 1.0, timestamp=1.0)
    stream.publish(a)
    stream.publish(a)  # a re-send after a reconnection
    b.apply(stream.after(b.position))
    assert b.fleet_posteriors()["SC"].alpha == pytest.approx(1.9)  # 0.9 * 1 + 1
    assert b.applied == 1


GOOD = {
    "v": "1",
    "robot": "x",
    "seq": "1",
    "kind": "reward",
    "arm": "ND",
    "time": "1",
    "value": "1",
}
HOSTILE = [
    {k: v for k, v in GOOD.items() if k != "value"},
    {**GOOD, "value": "nan"},
    {**GOOD, "value": "5"},
    {**GOOD, "arm": "XX"},
    {**GOOD, "seq": "-3"},
    {**GOOD, "kind": "boom"},
    {**GOOD, "time": "inf"},
    {**GOOD, "v": "2"},
    {**GOOD, "robot": ""},
    {**GOOD, "ctx": "[" * 5000},
    {**GOOD, "ctx": json.dumps({"a": "b" * 9000})},
    {**GOOD, "ctx": '{"a": NaN}'},
    {**GOOD, "evil": "1"},
    {**GOOD, "seq": "99999999999999999999"},
]


@pytest.mark.parametrize("fields", HOSTILE)
def test_hostile_entries_are_refused_and_change_no_posterior(fields: dict[str, str]) -> None:
    """A malformed or hostile entry is reported and skipped; the posteriors stay as they were."""
    member = robot("a", 1)
    before = member.to_dict()["state"]["fleet"]
    stream = Stream()
    stream.add(fields)
    problems = member.apply(stream.after(member.position)).problems
    assert len(problems) == 1 and "entry 1-0" in problems[0]
    assert member.to_dict()["state"]["fleet"] == before
    with pytest.raises(InvalidDataError):
        decode(stream.entries[0][1], NAMES)


def test_non_utf8_and_non_text_fields_are_refused() -> None:
    """Bytes that are not UTF-8, and values that are not text, never decode."""
    with pytest.raises(InvalidDataError, match="UTF-8"):
        decode({b"v": b"\xff\xfe"}, NAMES)
    with pytest.raises(InvalidDataError, match="mapping"):
        decode([1, 2], NAMES)  # type: ignore[arg-type]


@given(
    st.text(min_size=1, max_size=20).filter(lambda s: s.strip() and s.isprintable()),
    st.integers(1, 10**12),
    st.sampled_from(NAMES),
    st.floats(0, 1),
    st.floats(0, 2e9),
    st.dictionaries(st.text(max_size=5), st.one_of(st.integers(-9, 9), st.text(max_size=5))),
)
def test_entries_read_back_as_written(
    robot_id: str, seq: int, arm: str, value: float, time: float, context: dict[str, object]
) -> None:
    """encode then decode is the identity for every valid reward."""
    event = FleetEvent(robot_id, seq, "reward", arm, time, value, context)
    assert decode(encode(event), NAMES) == event


def test_stored_form_continues_exactly() -> None:
    """to_dict/from_dict keeps both posteriors, the tail, the position and the RNG."""
    a, b = robot("a", 1), robot("b", 2)
    stream = Stream()
    for step in range(6):
        a.update(NAMES[step], float(step % 2), timestamp=float(step))
        b.update(NAMES[-step - 1], 1.0, timestamp=float(step) + 0.5)
    stream.publish(b)
    a.apply(stream.after(a.position))
    copy = policy_from_dict(json.loads(json.dumps(a.to_dict())))
    assert isinstance(copy, FleetPolicy)
    assert copy.to_dict() == a.to_dict()
    assert [copy.select().name for _ in range(20)] == [a.select().name for _ in range(20)]
    stream.publish(a)
    for member in (a, copy):
        member.apply(stream.after(member.position))
    assert copy.posteriors() == a.posteriors() and copy.unpublished() == []


def test_refused_calls_change_nothing() -> None:
    """A bad reward, a foreign arm or a huge context leaves the policy byte for byte as it was."""
    member = robot("a", 1)
    member.update("ND", 1.0, timestamp=1.0)
    before = json.dumps(member.to_dict(), sort_keys=True)
    for call in (
        lambda: member.update("ND", 1.5, timestamp=2.0),
        lambda: member.update("nope", 1.0, timestamp=2.0),
        lambda: member.update("ND", 1.0, timestamp=math.nan),
        lambda: member.update("ND", 1.0, context={"x": "y" * 10000}, timestamp=2.0),
        lambda: member.add_arm(SPEECH_ARMS[0]),
        lambda: member.remove_arm("ND"),
    ):
        with pytest.raises(InvalidArgumentError):
            call()
        assert json.dumps(member.to_dict(), sort_keys=True) == before


@pytest.mark.parametrize(
    "change",
    [
        lambda s: s.update(seq=-1),
        lambda s: s.update(position="nope"),
        lambda s: s.update(tail=[{"v": "1"}]),
        lambda s: s.update(seen={"a": 0}),
        lambda s: s.update(incarnation=""),
        lambda s: s.update(origin={"policy": "nope"}),
    ],
)
def test_tampered_stored_forms_are_refused(change: object) -> None:
    """A stored fleet policy that does not read back is a StateFormatError."""
    stored = robot("a", 1).to_dict()
    change(stored["state"])  # type: ignore[operator]
    with pytest.raises(StateFormatError):
        FleetPolicy.from_dict(stored)


def test_a_per_robot_cold_start_stays_outside_the_shared_policy() -> None:
    """cold_start="robot" wraps the policy inside a ColdStart, keeping the cold start's settings."""
    inner = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=2, seed=3)
    shared = fleet_policy(inner, "sota-1", cold_start="robot")
    assert isinstance(shared, ColdStart) and isinstance(shared.policy, FleetPolicy)
    assert shared.pulls_per_arm == 2
    assert fleet_policy(shared, "sota-1") is shared
    with pytest.raises(InvalidArgumentError, match="cold_start"):
        fleet_policy(inner, "sota-1", cold_start="everyone")
    with pytest.raises(InvalidArgumentError):
        FleetPolicy(FleetPolicy(ThompsonSampling(SPEECH_ARMS), robot_id="x"), robot_id="y")


NOW = 1_765_765_000.0
ENTRY = {**GOOD, "time": repr(NOW)}


@pytest.mark.parametrize(
    "fields",
    [
        {**ENTRY, "seq": "\u00b2"},  # isdigit() is true, int() fails
        {**ENTRY, "seq": "0_1"},
        {**ENTRY, "seq": "01"},
        {**ENTRY, "value": "0_1"},  # float() reads it as 1.0
        {**ENTRY, "time": "1e300"},  # would reset every half-life posterior
        {**ENTRY, "time": "-5"},
        {**ENTRY, "time": repr(NOW + 3600)},  # an hour ahead of the reader's clock
        {**ENTRY, "time": "1"},  # 1970: beyond the window behind it
        {**ENTRY, "ctx": '{"people": 1e400}'},
        {**ENTRY, "ctx": '{"people": 1' + "0" * 400 + "}"},
        {**ENTRY, "ctx": '{"people": 1e13}'},
        {**ENTRY, "ctx": json.dumps({"a": {"b": {"c": {"d": {"e": 1}}}}})},
        {**ENTRY, "ctx": json.dumps({str(i): i for i in range(100)})},
        {**ENTRY, "ctx": json.dumps({"a": "b" * 300})},
    ],
)
def test_entries_are_read_field_by_field_against_the_readers_clock(
    fields: dict[str, str],
) -> None:
    """Strict integers and decimals, a time window, finite and bounded contexts (issue 24.4)."""
    member = robot("a", 1)
    before = member.to_dict()["state"]
    stream = Stream()
    stream.add(fields)
    stream.add({**ENTRY, "robot": "y"})  # sync continues past the bad entry
    result = member.apply(stream.after(member.position), now=NOW)
    assert len(result.problems) == 1 and "entry 1-0" in result.problems[0]
    assert [event.robot for event in result.events] == ["y"]
    after = member.to_dict()["state"]
    assert after["seen"] == {"y": 1} and after["fleet"] != before["fleet"]


def test_a_sequence_number_may_only_advance_by_small_steps() -> None:
    """A forged entry with a huge seq cannot silence the robot it names."""
    member = robot("a", 1)
    stream = Stream()
    stream.add({**ENTRY, "robot": "b#1", "seq": "1"})
    stream.add({**ENTRY, "robot": "b#1", "seq": str(10**15)})  # would hide b's next 10**15
    stream.add({**ENTRY, "robot": "b#1", "seq": "2"})
    result = member.apply(stream.after(member.position), now=NOW)
    assert [event.seq for event in result.events] == [1, 2]
    assert len(result.problems) == 1 and "jumps" in result.problems[0]
    assert member.seen() == {"b#1": 2}


def test_with_a_fleet_key_only_signed_entries_are_applied() -> None:
    """An entry without the fleet's HMAC, or altered after signing, is refused."""
    key = b"k" * 32
    member = robot("a", 1)
    stream = Stream()
    signed = encode(FleetEvent("b#1", 1, "reward", "ND", NOW, 1.0), key, "mall")
    stream.add(signed)
    stream.add({**signed, "seq": "2"})  # altered: the mac no longer matches
    stream.add(dict(ENTRY, robot="b#1", seq="3"))  # never signed
    stream.add(encode(FleetEvent("b#1", 4, "reward", "ND", NOW, 1.0), key, "other-fleet"))
    result = member.apply(stream.after(member.position), now=NOW, key=key, fleet="mall")
    assert [event.seq for event in result.events] == [1]
    assert len(result.problems) == 3 and all("mac" in p for p in result.problems)


def test_what_absorb_applied_replays_in_place() -> None:
    """receive + absorb, logged by take_unlogged and replayed, ends where the original did."""
    a, b = robot("a", 1), robot("b", 2)
    stream = Stream()
    start = json.loads(json.dumps(a.to_dict()))
    logged: list[object] = []
    for step in range(8):
        a.update(NAMES[step % 6], float(step % 2), timestamp=NOW + step)
        b.update(NAMES[-1 - step % 6], 1.0, timestamp=NOW + step + 0.5)
        stream.publish(b) if step % 3 else None
        stream.publish(a) if step % 2 else None
        a.receive(stream.after(a.position), now=NOW + 10)
        a.absorb()
        logged.append(a.take_unlogged())
    copy = policy_from_dict(start)
    assert isinstance(copy, FleetPolicy)
    for step in range(8):  # what the ledger replays: own rewards and fleet events, in order
        copy.update(NAMES[step % 6], float(step % 2), timestamp=NOW + step)
        copy.replay_logged({"type": "fleet", "batches": logged[step]})
    assert copy.to_dict() == a.to_dict()


def test_one_cold_start_for_the_fleet_counted_across_robots() -> None:
    """Three robots given one seed play different orders and about 30 cold-start pulls in all."""
    robots = [
        fleet_policy(ColdStart(ThompsonSampling(SPEECH_ARMS, seed=5), 5, seed=5), f"sota-{i}")
        for i in range(3)
    ]
    stream = Stream()
    orders: list[list[str]] = [[] for _ in robots]
    cold = 0
    for _ in range(30):
        for i, member in enumerate(robots):
            assert isinstance(member, FleetPolicy)
            member.apply(stream.after(member.position))  # the others' pulls, milliseconds old
            if member.is_cold_start():
                cold += 1
                orders[i].append(member.select().name)
            else:
                member.select()
            stream.publish(member)
    assert 30 <= cold <= 32
    assert len({tuple(order[:8]) for order in orders}) == 3
    assert all(not member.is_cold_start() for member in robots)  # type: ignore[attr-defined]
