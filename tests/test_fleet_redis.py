"""The fleet against a real redis-server: several robots, kills, partitions, hostile entries."""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import redis

from speechbandit import SPEECH_ARMS, ColdStart, InvalidArgumentError, Learner, ThompsonSampling
from speechbandit.errors import AuthError
from speechbandit.fleet import fleet_status, open_learner
from speechbandit.fleet.events import decode

from .fleet_helpers import Proxy, RedisServer, free_port, redis_binary_or_skip

ROBOT = Path(__file__).with_name("fleet_robot.py")


NAMES = [arm.name for arm in SPEECH_ARMS]
STREAM = "speechbandit:fleet:{}:events"


def shared(seed: int, forgetting: float = 0.98) -> ColdStart:
    return ColdStart(
        ThompsonSampling(SPEECH_ARMS, forgetting=forgetting, seed=seed), pulls_per_arm=1, seed=seed
    )


def stream_fold(
    url: str, fleet: str, forgetting: float = 0.98
) -> tuple[dict[str, Any], int, float]:
    """The fold of the whole stream by a fresh policy: posteriors, reward count, reward sum."""
    client = redis.Redis.from_url(url)
    policy = ThompsonSampling(SPEECH_ARMS, forgetting=forgetting, seed=0)
    seen: dict[str, int] = {}
    count, total = 0, 0.0
    for _, fields in client.xrange(STREAM.format(fleet)):
        event = decode(fields, NAMES)
        if event.kind != "reward" or event.seq <= seen.get(event.robot, 0):
            continue
        seen[event.robot] = event.seq
        assert event.value is not None
        policy.update(event.arm, event.value, timestamp=event.time)
        count, total = count + 1, total + event.value
    client.close()
    return dict(policy.posteriors()), count, total


def spawn(url: str, fleet: str, robot: str, store: Path, total: int, seed: int, pause: float = 0.0):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen(
        [
            sys.executable,
            str(ROBOT),
            url,
            fleet,
            robot,
            str(store),
            str(total),
            str(seed),
            str(pause),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def acknowledged(lines: str) -> dict[str, float]:
    found: dict[str, float] = {}
    for line in lines.splitlines():
        if line.startswith("ack "):
            _, decision_id, value = line.split()
            found[decision_id] = float(value)
    return found


def converge(url: str, fleet: str, stores: dict[str, Path]) -> list[dict[str, Any]]:
    """Reopen every robot's store on the fleet, let each catch up, return their posteriors."""
    posteriors = []
    for robot, store in stores.items():
        with Learner.open(store, fleet=url, fleet_name=fleet, robot_id=robot) as learner:
            assert learner._attached[0].wait(timeout=20)
            posteriors.append(learner.posteriors())
    return posteriors


def test_three_robot_processes_learn_one_posterior(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """300 decisions each with late and missing rewards: every robot holds the stream's fold."""
    stores = {f"sota-{i}": tmp_path / f"sota-{i}.db" for i in range(3)}
    robots = [
        spawn(redis_server.url, "mall-3f", robot, store, 300, seed=i)
        for i, (robot, store) in enumerate(stores.items())
    ]
    acks: dict[str, float] = {}
    for process in robots:
        out, err = process.communicate(timeout=120)
        assert process.returncode == 0, err
        assert out.rstrip().endswith("done")
        acks.update(acknowledged(out))
    fold, count, total = stream_fold(redis_server.url, "mall-3f")
    assert count == len(acks) and total == pytest.approx(sum(acks.values()))
    assert 600 < count < 900  # about four in five of 900 decisions were rewarded
    for posterior in converge(redis_server.url, "mall-3f", stores):
        assert posterior == fold


def test_redis_and_robots_killed_mid_run_lose_nothing(tmp_path: Path) -> None:
    """Redis killed and restarted ten times, robots killed and resumed: nothing lost or doubled."""
    redis_binary_or_skip()
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start()
    rng = np.random.default_rng(7)
    stores = {f"sota-{i}": tmp_path / f"sota-{i}.db" for i in range(3)}
    seeds = {robot: i for i, robot in enumerate(stores)}
    running = {r: spawn(server.url, "mall", r, s, 250, seeds[r], 0.004) for r, s in stores.items()}
    acks: dict[str, float] = {}
    kills = 0
    try:
        for round_ in range(10):
            time.sleep(float(rng.uniform(0.15, 0.35)))
            server.kill()
            time.sleep(float(rng.uniform(0.02, 0.2)))
            server.start()
            if round_ % 3 == 0:  # and SIGKILL a robot at a random moment, then resume it
                robot = str(rng.choice(list(stores)))
                process = running[robot]
                if process.poll() is None:
                    process.kill()
                    kills += 1
                out, _ = process.communicate(timeout=30)
                acks.update(acknowledged(out))
                running[robot] = spawn(
                    server.url, "mall", robot, stores[robot], 250, seeds[robot], 0.004
                )
        for process in running.values():
            out, err = process.communicate(timeout=120)
            assert process.returncode == 0, err
            acks.update(acknowledged(out))
        assert kills >= 1
        fold, count, total = stream_fold(server.url, "mall")
        ledgers: dict[str, float] = {}
        for store in stores.values():
            with Learner.open(store, readonly=True) as learner:
                for decision_id in learner.decision_ids():
                    reward = learner.decision(decision_id).rewards.get("R_u")
                    if reward is not None:
                        ledgers[decision_id] = float(reward.value)
        assert set(acks) <= set(ledgers)  # every acknowledged reward is in its robot's ledger
        assert count == len(ledgers) and total == pytest.approx(sum(ledgers.values()))
        for posterior in converge(server.url, "mall", stores):
            assert posterior == fold
    finally:
        for process in running.values():
            if process.poll() is None:
                process.kill()
        server.kill()


def test_a_partitioned_robot_keeps_serving_and_converges(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """A robot cut off from Redis decides and learns alone, then joins the fleet's posterior."""
    proxy = Proxy(redis_server.port)
    try:
        cut_off = Learner.open(
            tmp_path / "a.db", shared(1), fleet=proxy.url, fleet_name="f", robot_id="a"
        )
        online = Learner.open(
            tmp_path / "b.db", shared(2), fleet=redis_server.url, fleet_name="f", robot_id="b"
        )
        proxy.cut()
        for step in range(40):
            for learner in (cut_off, online):
                decision = learner.decide()
                learner.reward(decision.id, float(step % 3 == 0))
        sync_a, sync_b = cut_off._attached[0], online._attached[0]
        assert not sync_a.connected and len(sync_a.policy.unpublished()) > 0
        assert sync_b.wait(timeout=10)
        assert cut_off.posteriors() != online.posteriors()
        proxy.heal()
        assert sync_a.wait(timeout=20) and sync_b.wait(timeout=20)
        fold, count, _ = stream_fold(redis_server.url, "f")
        assert count == 80
        assert cut_off.posteriors() == online.posteriors() == fold
        cut_off.close()
        online.close()
    finally:
        proxy.close()


def test_hostile_stream_entries_are_skipped_and_audited(
    redis_server: RedisServer, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Malformed entries never crash the loop or change a posterior; each leaves an audit line."""
    client = redis.Redis.from_url(redis_server.url)
    stream = STREAM.format("f")
    with Learner.open(
        tmp_path / "a.db", shared(1), fleet=redis_server.url, fleet_name="f", robot_id="a"
    ) as learner:
        sync = learner._attached[0]
        client.xadd(stream, {"v": "1", "robot": "evil", "seq": "1", "kind": "reward"})
        client.xadd(
            stream,
            {
                "v": "1",
                "robot": "evil",
                "seq": "2",
                "kind": "reward",
                "arm": "ND",
                "time": "1",
                "value": "nan",
            },
        )
        client.xadd(
            stream,
            {
                "v": "1",
                "robot": "evil",
                "seq": "3",
                "kind": "reward",
                "arm": "ZZ",
                "time": "1",
                "value": "1",
            },
        )
        client.xadd(stream, {"v": "1", "blob": "x" * 100_000})
        with caplog.at_level(logging.WARNING, logger="speechbandit.fleet.audit"):
            decision = learner.decide()
            learner.reward(decision.id, 1.0)
            assert sync.wait(timeout=10)
        fold, count, _ = stream_fold_valid(redis_server.url, "f")
        assert count == 1 and learner.posteriors() == fold
        assert sync.skipped == 4
        audits = [r.getMessage() for r in caplog.records if r.name == "speechbandit.fleet.audit"]
        assert len(audits) == 4 and any("lacks the field" in a for a in audits)
        assert all(len(a) < 400 for a in audits)  # a huge entry is not copied into the log
    client.close()


def stream_fold_valid(url: str, fleet: str) -> tuple[dict[str, Any], int, float]:
    client = redis.Redis.from_url(url)
    stream = STREAM.format(fleet)
    valid = []
    for entry_id, fields in client.xrange(stream):
        try:
            valid.append((entry_id, decode(fields, NAMES)))
        except ValueError:
            continue
    valid = [(entry_id, event) for entry_id, event in valid if event.kind == "reward"]
    policy = ThompsonSampling(SPEECH_ARMS, forgetting=0.98, seed=0)
    for _, event in valid:
        assert event.value is not None
        policy.update(event.arm, event.value, timestamp=event.time)
    client.close()
    return dict(policy.posteriors()), len(valid), 0.0


def test_a_robot_joining_late_starts_from_the_snapshot(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """Snapshots cover the trimmed part of the stream; a new robot starts from one exactly."""
    first = open_learner(
        tmp_path / "a.db",
        shared(1),
        fleet=redis_server.url,
        fleet_name="f",
        robot_id="a",
        snapshot_every=40,
    )
    for step in range(200):
        decision = first.decide()
        first.reward(decision.id, float(step % 4 == 0))
        if step % 20 == 0:
            first._attached[0].wait(timeout=10)
    assert first._attached[0].wait(timeout=10)
    client = redis.Redis.from_url(redis_server.url)
    assert client.xlen(STREAM.format("f")) < 150  # trimmed to what snapshots cover
    late = Learner.open(
        tmp_path / "b.db", shared(2), fleet=redis_server.url, fleet_name="f", robot_id="b"
    )
    assert late._attached[0].wait(timeout=10)
    assert late.posteriors() == first.posteriors()
    first.close()
    late.close()
    client.close()


def test_redis_that_lost_everything_gets_the_recent_rewards_again(tmp_path: Path) -> None:
    """A Redis restarted empty (no persistence) is sent every reward of the last seconds again."""
    redis_binary_or_skip()
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start()
    try:
        with Learner.open(
            tmp_path / "a.db", shared(1), fleet=server.url, fleet_name="f", robot_id="a"
        ) as learner:
            for step in range(10):
                learner.reward(learner.decide().id, float(step % 2))
            assert learner._attached[0].wait(timeout=10)
            server.kill()
            for item in server.folder.iterdir():  # everything Redis had is gone
                if item.is_dir():
                    for inner in item.iterdir():
                        inner.unlink()
                    item.rmdir()
                else:
                    item.unlink()
            server.start()
            assert learner._attached[0].wait(timeout=10)
            _, count, _ = stream_fold(server.url, "f")
            assert count == 10
    finally:
        server.kill()


def test_credentials_come_from_the_environment_never_the_url(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A URL with a password is refused unechoed; env credentials work; wrong ones fail."""
    redis_binary_or_skip()
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start("--requirepass", "s3cret-pass")
    try:
        with pytest.raises(InvalidArgumentError) as refused:
            Learner.open(
                tmp_path / "a.db",
                shared(1),
                fleet=f"redis://:s3cret-pass@127.0.0.1:{server.port}/0",
                fleet_name="f",
                robot_id="a",
            )
        assert "s3cret" not in str(refused.value)
        assert not (tmp_path / "a.db").exists()
        monkeypatch.setenv("SPEECHBANDIT_FLEET_PASSWORD", "wrong")
        with pytest.raises(AuthError) as denied:
            Learner.open(
                tmp_path / "a.db", shared(1), fleet=server.url, fleet_name="f", robot_id="a"
            )
        assert "wrong" not in str(denied.value)
        secret = tmp_path / "password"
        secret.write_text("s3cret-pass\n")
        monkeypatch.delenv("SPEECHBANDIT_FLEET_PASSWORD")
        monkeypatch.setenv("SPEECHBANDIT_FLEET_PASSWORD_FILE", str(secret))
        secret.chmod(0o644)  # readable by others: refused, unechoed
        with pytest.raises(InvalidArgumentError, match="chmod 600") as exposed:
            Learner.open(
                tmp_path / "a.db", shared(1), fleet=server.url, fleet_name="f", robot_id="a"
            )
        assert "s3cret" not in str(exposed.value) and not (tmp_path / "a.db").exists()
        secret.chmod(0o600)
        with Learner.open(
            tmp_path / "a.db", shared(1), fleet=server.url, fleet_name="f", robot_id="a"
        ) as learner:
            learner.reward(learner.decide().id, 1.0)
            assert learner._attached[0].wait(timeout=10)
    finally:
        server.kill()


def test_fleet_status_shows_robots_lag_and_posteriors(
    redis_server: RedisServer, tmp_path: Path
) -> None:
    """``speechbandit fleet status`` lists each robot and the fold of the stream."""
    learners = [
        Learner.open(
            tmp_path / f"{r}.db", shared(i), fleet=redis_server.url, fleet_name="f", robot_id=r
        )
        for i, r in enumerate(("sota-1", "sota-2"))
    ]
    for learner in learners:
        for _ in range(5):
            learner.reward(learner.decide().id, 1.0)
    for learner in learners:
        assert learner._attached[0].wait(timeout=10)
    for learner in learners:
        assert learner._attached[0].wait(timeout=10)
        learner._attached[0].heartbeat()
    status = fleet_status(redis_server.url, "f")
    assert [r["robot"] for r in status["robots"]] == ["sota-1", "sota-2"]
    assert all(r["lag"] == 0 for r in status["robots"])
    alpha, beta = status["posteriors"]["SC"]
    assert (alpha, beta) == (learners[0].posterior("SC").alpha, learners[0].posterior("SC").beta)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "speechbandit.cli",
            "fleet",
            "status",
            redis_server.url,
            "--fleet",
            "f",
        ],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    ).stdout
    entries = redis.Redis.from_url(redis_server.url).xlen(STREAM.format("f"))
    assert entries >= 10 + 6  # the rewards and the fleet's one cold start (6 pulls)
    assert "sota-1" in out and "sota-2" in out and f"{entries} entries" in out
    for learner in learners:
        learner.close()


def test_fleet_arguments_are_checked_before_anything_is_created(tmp_path: Path) -> None:
    """A bad fleet URL, name or a missing robot_id is refused and leaves no store."""
    for kwargs in (
        {"fleet": "http://x", "fleet_name": "f", "robot_id": "a"},
        {"fleet": "redis://127.0.0.1:1/0", "fleet_name": "bad name!", "robot_id": "a"},
        {"fleet": "redis://127.0.0.1:1/0", "fleet_name": "f"},
        {"fleet_name": "f", "robot_id": "a"},
    ):
        with pytest.raises(InvalidArgumentError):
            Learner.open(tmp_path / "a.db", shared(1), **kwargs)  # type: ignore[arg-type]
        assert list(tmp_path.iterdir()) == []


def test_rediss_with_the_fleets_ca(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """rediss:// works with SPEECHBANDIT_FLEET_CA and refuses a server it cannot verify."""
    redis_binary_or_skip()
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("openssl is not installed")
    certs = tmp_path / "certs"
    certs.mkdir()

    def run(*args: str) -> None:
        subprocess.run([openssl, *args], cwd=certs, check=True, capture_output=True)

    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-days",
        "1",
        "-subj",
        "/CN=fleet-ca",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
    )
    run(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-subj",
        "/CN=127.0.0.1",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
    )
    (certs / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1\n")
    run(
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-days",
        "1",
        "-extfile",
        "ext.cnf",
        "-out",
        "server.pem",
    )
    folder = tmp_path / "redis"
    folder.mkdir()
    tls_port = free_port()
    process = subprocess.Popen(
        [
            shutil.which("redis-server") or "redis-server",
            "--port",
            "0",
            "--tls-port",
            str(tls_port),
            "--bind",
            "127.0.0.1",
            "--tls-cert-file",
            str(certs / "server.pem"),
            "--tls-key-file",
            str(certs / "server.key"),
            "--tls-ca-cert-file",
            str(certs / "ca.pem"),
            "--tls-auth-clients",
            "no",
            "--dir",
            str(folder),
            "--save",
            "",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        url = f"rediss://127.0.0.1:{tls_port}/0"
        deadline = time.monotonic() + 60  # generous: a loaded machine is slow, a pass is not
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", tls_port), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.05)
        with pytest.raises(AuthError, match="TLS"):
            Learner.open(tmp_path / "a.db", shared(1), fleet=url, fleet_name="f", robot_id="a")
        monkeypatch.setenv("SPEECHBANDIT_FLEET_CA", str(certs / "ca.pem"))
        with Learner.open(
            tmp_path / "a.db", shared(1), fleet=url, fleet_name="f", robot_id="a"
        ) as learner:
            learner.reward(learner.decide().id, 1.0)
            assert learner._attached[0].wait(timeout=10)
            assert learner._attached[0].connected
    finally:
        process.kill()
        process.wait()
