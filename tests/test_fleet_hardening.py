"""The fleet against a hostile and faulty world (issue 24): durable re-sends, forged entries,
refused credentials that come back, configuration mistakes named at open, bounded status,
contextual policies, one cold start for the fleet, and fleet entries in the ledger (issue 27)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import redis

from speechbandit import (
    SPEECH_ARMS,
    ColdStart,
    ContextSpec,
    InvalidArgumentError,
    Learner,
    LinUCB,
    LogisticThompson,
    ThompsonSampling,
)
from speechbandit.context import Continuous
from speechbandit.fleet import FleetPolicy, UnavailableError, fleet_status, open_learner
from speechbandit.fleet.events import FleetEvent, encode, sign
from speechbandit.ledger import open_store

from .fleet_helpers import RedisServer, free_port

NAMES = [arm.name for arm in SPEECH_ARMS]
STREAM = "speechbandit:fleet:{}:events"
KEY = "a-fleet-key-of-32-characters-ok!"


def shared(seed: int) -> ColdStart:
    return ColdStart(
        ThompsonSampling(SPEECH_ARMS, forgetting=0.98, seed=seed), pulls_per_arm=1, seed=seed
    )


def sync_of(learner: Learner) -> Any:
    return learner._attached[0]


def member(learner: Learner) -> FleetPolicy:
    policy = learner.policy
    found = policy if isinstance(policy, FleetPolicy) else policy.policy  # type: ignore[attr-defined]
    assert isinstance(found, FleetPolicy)
    return found


ROBOT_A = """
import sys, time
from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
url, store = sys.argv[1:3]
policy = ColdStart(ThompsonSampling(SPEECH_ARMS, forgetting=0.98, seed=1), pulls_per_arm=1, seed=1)
with Learner.open(store, policy, fleet=url, fleet_name="f", robot_id="a") as learner:
    sync = learner._attached[0]
    assert sync.wait(timeout=20)
    for step in range(8):
        learner.reward(learner.decide().id, float(step % 2))
    assert sync.wait(timeout=20)  # the last reward came back from the stream
    learner.decide()  # a later event: the ledger now records that the stream echoed it
    policy = sync.policy
    print("ready", policy.source, max(e.seq for e in policy.resend()), flush=True)
    time.sleep(600)
"""


@pytest.mark.slow
def test_a_reward_redis_lost_with_its_robot_is_sent_again(tmp_path: Path) -> None:
    """SIGKILL Redis and a robot together, its last reward gone from the stream: every robot
    ends holding it (the re-send list is in the robot's ledger, not only in its memory)."""
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process: subprocess.Popen[str] | None = None
    try:
        with Learner.open(
            tmp_path / "b.db", shared(2), fleet=server.url, fleet_name="f", robot_id="b"
        ) as b:
            b.reward(b.decide().id, 1.0)
            assert sync_of(b).wait(timeout=10)
        # b is down now; a decides and learns; a and Redis then die together
        process = subprocess.Popen(
            [sys.executable, "-c", ROBOT_A, server.url, str(tmp_path / "a.db")],
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert process.stdout is not None
        line = process.stdout.readline().split()
        assert line[0] == "ready", line
        source, last = line[1], int(line[2])
        process.send_signal(signal.SIGKILL)
        process.wait()
        server.kill()
        # Redis comes back without a's last reward (appendfsync everysec losing its last second)
        server.start()
        client = redis.Redis.from_url(server.url)
        lost = [
            entry_id
            for entry_id, fields in client.xrange(STREAM.format("f"))
            if fields[b"robot"].decode() == source and int(fields[b"seq"]) == last
        ]
        assert len(lost) == 1
        client.xdel(STREAM.format("f"), *lost)
        client.close()
        server.kill()
        server.start()
        held = []
        for robot, store in (("a", tmp_path / "a.db"), ("b", tmp_path / "b.db")):
            with Learner.open(store, fleet=server.url, fleet_name="f", robot_id=robot) as learner:
                assert sync_of(learner).wait(timeout=20)
                held.append((member(learner).seen().get(source), learner.posteriors()))
        assert held[0][0] == held[1][0] == last
        assert held[0][1] == held[1][1]
    finally:
        if process is not None:
            if process.poll() is None:
                process.kill()
            process.wait()
            if process.stdout is not None:
                process.stdout.close()
        server.kill()


@pytest.mark.slow
def test_a_cut_off_robots_ledger_grows_linearly(tmp_path: Path) -> None:
    """While Redis is unreachable the unpublished tail is stored once, not in every checkpoint."""
    url = f"redis://127.0.0.1:{free_port()}/0"  # nobody listens there
    sizes = []
    with open_learner(
        tmp_path / "a.jsonl", shared(1), fleet=url, fleet_name="f", robot_id="a", start=False
    ) as learner:
        for _block in range(3):
            for step in range(80):
                learner.reward(learner.decide().id, float(step % 3 == 0))
            sizes.append((tmp_path / "a.jsonl").stat().st_size)
        assert len(member(learner).unpublished()) == 240 + 6
        posteriors = learner.posteriors()
    growth = [sizes[0], sizes[1] - sizes[0], sizes[2] - sizes[1]]
    assert growth[2] < 1.25 * growth[0], growth  # quadratic would double each block
    with Learner.open(tmp_path / "a.jsonl", readonly=True) as again:  # replayed from the events
        assert again.posteriors() == posteriors
        assert len(member(again).unpublished()) == 246


@pytest.mark.slow
def test_a_fleet_robot_checkpoints_at_the_usual_cadence_and_reopens_exactly(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """Applied fleet entries are ledger events: checkpoints every 64 decisions, exact replay."""
    a = Learner.open(
        tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
    )
    b = Learner.open(
        tmp_path / "b.db", shared(2), fleet=redis_server.url, fleet_name="f", robot_id="b"
    )
    for step in range(100):
        for learner in (a, b):
            learner.reward(learner.decide().id, float(step % 4 == 0))
        if step % 10 == 0:
            sync_of(a).wait(timeout=10)
    assert sync_of(a).wait(timeout=10) and sync_of(b).wait(timeout=10)
    a.decide()  # logs what a took in last
    state = json.dumps(member(a).to_dict(), sort_keys=True)
    a.close()
    b.close()
    store = open_store(tmp_path / "a.db", readonly=True)
    kinds = [event["type"] for _, event in store.events()]
    checkpoints = [seq for seq, event in store.events(checkpoints=True) if "checkpoint" in event]
    store.close()
    assert kinds.count("fleet") > 10
    assert len(checkpoints) <= 101 // 64 + 2  # not one per decision
    with Learner.open(tmp_path / "a.db", readonly=True) as again:
        assert json.dumps(member(again).to_dict(), sort_keys=True) == state


def xadd(client: redis.Redis, fields: dict[str, str]) -> None:
    client.xadd(STREAM.format("f"), fields)  # type: ignore[arg-type]


@pytest.mark.slow
def test_hostile_entries_are_skipped_counted_and_never_applied(
    redis_server: RedisServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Forged and out-of-bounds entries (issue 24.4): skipped, audited, counted, sync goes on."""
    monkeypatch.setenv("SPEECHBANDIT_FLEET_KEY", KEY)
    key = KEY.encode()
    a = Learner.open(
        tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
    )
    b = Learner.open(
        tmp_path / "b.db", shared(2), fleet=redis_server.url, fleet_name="f", robot_id="b"
    )
    client = redis.Redis.from_url(redis_server.url)
    for learner in (a, b):
        learner.reward(learner.decide().id, 1.0)
    assert sync_of(a).wait(timeout=10) and sync_of(b).wait(timeout=10)
    before = a.posteriors()
    victim = member(b).source
    now = time.time()
    good = encode(FleetEvent(victim, 1, "reward", "ND", now, 1.0), key, "f")
    hostile = [
        {**good, "seq": str(10**12)},  # another robot's identity, unsigned: a forged mac
        encode(FleetEvent(victim, 10**12, "reward", "ND", now, 1.0), key, "f"),  # signed, a jump
        encode(FleetEvent("x#1", 1, "reward", "ND", 1e300, 1.0), key, "f"),
        {**encode(FleetEvent("x#1", 1, "reward", "ND", now, 1.0)), "seq": "\u00b2"},
        {**encode(FleetEvent("x#1", 1, "reward", "ND", now, 1.0)), "time": "-5"},
        {**encode(FleetEvent("x#1", 1, "reward", "ND", now, 1.0)), "value": "0_1"},
        {**encode(FleetEvent("x#1", 1, "reward", "ND", now, 1.0)), "ctx": '{"p": 1e400}'},
    ]
    for fields in hostile:
        xadd(client, fields)
    for fields in hostile[3:]:  # the same mistakes, signed by a key holder
        xadd(client, {**fields, "mac": sign(fields, key, "f")})
    assert sync_of(a).wait(timeout=10)
    assert a.posteriors() == before  # nothing applied
    b.reward(b.decide().id, 0.0)  # and the sync continues
    assert sync_of(b).wait(timeout=10) and sync_of(a).wait(timeout=10)
    assert a.posteriors() == b.posteriors() != before
    assert sync_of(a).skipped == len(hostile) + 4
    sync_of(a).heartbeat()
    sync_of(b).heartbeat()
    status = fleet_status(redis_server.url, "f")
    assert status["signed"] and status["skipped"] >= 2 * (len(hostile) + 4)
    assert {r["robot"]: r["skipped"] for r in status["robots"]} == {
        "a": len(hostile) + 4,
        "b": len(hostile) + 4,
    }
    a.close()
    b.close()
    client.close()


def test_sync_recovers_by_itself_after_refused_credentials(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The password refused for a while (and Redis down for a while): sync comes back alone."""
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start("--requirepass", "pass-one")
    monkeypatch.setenv("SPEECHBANDIT_FLEET_PASSWORD", "pass-one")
    try:
        learner = Learner.open(
            tmp_path / "a.db", shared(1), fleet=server.url, fleet_name="f", robot_id="a"
        )
        assert sync_of(learner).wait(timeout=10)
        admin = redis.Redis.from_url(server.url, password="pass-one")
        admin.config_set("requirepass", "pass-two")
        admin.client_kill_filter(skipme=True, _type="normal")
        admin.close()
        for _ in range(5):
            learner.reward(learner.decide().id, 1.0)
        time.sleep(2.0)  # the password fails for 2 s
        assert not sync_of(learner).connected and member(learner).unpublished()
        admin = redis.Redis.from_url(server.url, password="pass-two")
        admin.config_set("requirepass", "pass-one")
        admin.close()
        assert sync_of(learner).wait(timeout=20)
        server.kill()  # and an outage
        learner.reward(learner.decide().id, 1.0)
        server.start("--requirepass", "pass-one")
        assert sync_of(learner).wait(timeout=20)
        assert not member(learner).unpublished()
        learner.close()
    finally:
        server.kill()


def test_tls_and_scheme_mistakes_fail_at_open(
    redis_server: RedisServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A missing CA file, a CA without rediss://, rediss:// to a plain port: the cause, at open."""
    plain = f"rediss://127.0.0.1:{redis_server.port}/0"
    with pytest.raises(InvalidArgumentError, match="does not speak TLS"):
        Learner.open(tmp_path / "a.db", shared(1), fleet=plain, fleet_name="f", robot_id="a")
    monkeypatch.setenv("SPEECHBANDIT_FLEET_CA", str(tmp_path / "missing.pem"))
    with pytest.raises(InvalidArgumentError, match="not a readable file"):
        Learner.open(tmp_path / "a.db", shared(1), fleet=plain, fleet_name="f", robot_id="a")
    with pytest.raises(InvalidArgumentError, match="not TLS"):
        Learner.open(
            tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
        )
    assert not (tmp_path / "a.db").exists()


@pytest.mark.parametrize(
    "url",
    [
        "redis://127.0.0.1:99999/0",
        "redis://127.0.0.1:port/0",
        "redis://::1:6379/0",
        "redis://[::1/0",
        "redis://127.0.0.1:6379/zero",
    ],
)
def test_a_bad_port_or_ipv6_literal_is_a_clear_error(url: str, tmp_path: Path) -> None:
    with pytest.raises(InvalidArgumentError, match="fleet"):
        fleet_status(url, "f")
    with pytest.raises(InvalidArgumentError, match="fleet"):
        Learner.open(tmp_path / "a.db", shared(1), fleet=url, fleet_name="f", robot_id="a")
    assert not (tmp_path / "a.db").exists()


def test_an_ipv6_literal_in_brackets_works(tmp_path: Path) -> None:
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    try:
        server.start("--bind", "127.0.0.1 ::1")
    except RuntimeError:
        pytest.skip("no IPv6 loopback here")
    try:
        try:
            status = fleet_status(f"redis://[::1]:{server.port}/0", "f")
        except UnavailableError:
            pytest.skip("no IPv6 loopback here")
        raise AssertionError(status)  # pragma: no cover (no fleet f there)
    except InvalidArgumentError as exc:
        assert "no fleet named 'f'" in str(exc) and "[::1]" in str(exc)
    finally:
        server.kill()


def test_fleet_status_on_malformed_keys_is_a_clear_answer(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """Malformed heartbeats are left out and counted; a key of the wrong type is named."""
    with Learner.open(
        tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
    ) as learner:
        learner.reward(learner.decide().id, 1.0)
        assert sync_of(learner).wait(timeout=10)
        sync_of(learner).heartbeat()
    client = redis.Redis.from_url(redis_server.url)
    robots = "speechbandit:fleet:f:robots"
    client.hset(robots, "evil", json.dumps({"time": "soon", "position": 5}))
    client.hset(robots, "worse", "{not json")
    client.hset(robots, "list", "[1, 2]")
    client.hset(robots, "nan", json.dumps({"time": 1.0, "position": "1-0", "unpublished": -1}))
    status = fleet_status(redis_server.url, "f")
    assert [r["robot"] for r in status["robots"]] == ["a"] and status["bad_heartbeats"] == 4
    sc = learner.posteriors()["SC"]
    assert status["posteriors"]["SC"] == (sc.alpha, sc.beta)
    client.delete("speechbandit:fleet:g:events")
    client.set("speechbandit:fleet:g:events", "a string, not a stream")
    with pytest.raises(UnavailableError, match="another kind of value"):
        fleet_status(redis_server.url, "g")
    client.close()


def test_a_misspelt_fleet_name_lists_the_fleets_there(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    for name in ("mall-3f", "museum"):
        with open_learner(
            tmp_path / f"{name}.db",
            shared(1),
            fleet=redis_server.url,
            fleet_name=name,
            robot_id="a",
        ) as learner:
            learner.reward(learner.decide().id, 1.0)
            assert sync_of(learner).wait(timeout=10)
    with pytest.raises(InvalidArgumentError, match=r"no fleet named 'mall-3F'.*mall-3f, museum"):
        fleet_status(redis_server.url, "mall-3F")


@pytest.mark.slow
def test_fleet_status_is_bounded_per_call(
    redis_server: RedisServer, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With 20,000 entries on the stream status reads the robots' heartbeats, not the stream."""
    with Learner.open(
        tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
    ) as learner:
        learner.reward(learner.decide().id, 1.0)
        assert sync_of(learner).wait(timeout=10)
        sync_of(learner).heartbeat()
        source = member(learner).source
    client = redis.Redis.from_url(redis_server.url)
    pipe = client.pipeline(transaction=False)
    now = time.time()
    for seq in range(100, 20_100):
        pipe.xadd(STREAM.format("f"), encode(FleetEvent(source, seq, "reward", "SC", now, 1.0)))
    pipe.execute()
    client.close()
    import speechbandit.fleet.link as link

    reads: list[int] = []
    original = link.FleetLink.read

    def counted(self: Any, after: str, **kwargs: Any) -> Any:
        found = original(self, after, **kwargs)
        reads.append(len(found))
        return found

    monkeypatch.setattr(link.FleetLink, "read", counted)
    status = fleet_status(redis_server.url, "f")
    assert status["posteriors_from"] == "heartbeat" and sum(reads) == 0
    assert status["robots"][0]["lag"] == 1000  # counted up to the limit
    r = redis.Redis.from_url(redis_server.url)
    r.delete("speechbandit:fleet:f:robots")
    r.close()
    status = fleet_status(redis_server.url, "f")  # no heartbeat: a bounded fold
    assert status["posteriors_from"] == "fold" and sum(reads) <= 5000


@pytest.mark.parametrize("kind", ["logistic", "linucb"])
def test_contextual_policies_work_in_a_fleet(
    kind: str, redis_server: RedisServer, tmp_path: Path
) -> None:
    """Their updates in stream order are deterministic: every robot ends with one fold."""
    spec = ContextSpec({"crowd": ("no", "yes"), "people": Continuous("people", scale=5)})
    robots = []
    for robot in ("a", "b"):
        policy = (
            LogisticThompson(SPEECH_ARMS, spec, seed=3)
            if kind == "logistic"
            else LinUCB(SPEECH_ARMS, spec, seed=3)
        )
        robots.append(
            Learner.open(
                tmp_path / f"{robot}.db",
                policy,
                fleet=redis_server.url,
                fleet_name="f",
                robot_id=robot,
            )
        )
    rng = np.random.default_rng(1)
    for _ in range(12):
        for learner in robots:
            context = {"crowd": str(rng.choice(["no", "yes"])), "people": int(rng.integers(1, 9))}
            decision = learner.decide(context)
            learner.reward(decision.id, float(rng.random() < 0.5))
    for learner in robots:
        assert sync_of(learner).wait(timeout=10)
    for learner in robots:
        assert sync_of(learner).wait(timeout=10)
    folds = [json.dumps(member(r).snapshot()["policy"]["state"], sort_keys=True) for r in robots]
    assert folds[0] == folds[1]
    lives = [member(r).policy.to_dict()["state"] for r in robots]
    assert {k: v for k, v in lives[0].items() if k != "rng"} == {
        k: v for k, v in lives[1].items() if k != "rng"
    }
    with pytest.raises(InvalidArgumentError, match="shared with the fleet"):
        robots[0].decide({"crowd": "no", "people": 1e13})
    for learner in robots:
        learner.close()


@pytest.mark.slow
def test_three_robots_sharing_one_seed_share_one_cold_start(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """Three different cold-start orders, about 30 cold-start decisions in all (not 90)."""
    robots = [
        Learner.open(
            tmp_path / f"r{i}.db",
            ColdStart(ThompsonSampling(SPEECH_ARMS, seed=7), pulls_per_arm=5, seed=7),
            fleet=redis_server.url,
            fleet_name="f",
            robot_id=f"sota-{i}",
        )
        for i in range(3)
    ]
    orders: list[list[str]] = [[] for _ in robots]
    for _ in range(30):
        for i, learner in enumerate(robots):
            assert sync_of(learner).wait(timeout=10)
            decision = learner.decide()
            if decision.cold_start:
                orders[i].append(decision.arm.name)
            learner.reward(decision.id, 1.0)
    total = sum(len(order) for order in orders)
    assert 30 <= total <= 32, orders
    assert len({tuple(order[:6]) for order in orders}) == 3
    for learner in robots:
        learner.close()
