"""robot.toml ``[fleet]``: two ``speechbandit run`` robots on a real redis-server; the console."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from speechbandit.ledger import Learner, interactions
from speechbandit.robot.config import ConfigError, parse_config

from .fleet_helpers import RedisServer
from .test_robot_run import read_until, write_config
from .test_wire_context import Browser


def parse(fleet: dict[str, Any], **store: Any) -> Any:
    return parse_config({"store": {"path": "a.db", **store}, "fleet": fleet}, base=".")


@pytest.mark.parametrize(
    ("fleet", "store", "message"),
    [
        (
            {"url": "redis://robot:secret@127.0.0.1:6379/0", "name": "mall"},
            {"robot_id": "sota-1"},
            r"\[fleet\] url: must not hold a user name or password: set "
            "SPEECHBANDIT_FLEET_USERNAME",
        ),
        (
            {"url": "redis://:secret@127.0.0.1/0", "name": "mall"},
            {"robot_id": "sota-1"},
            r"\[fleet\] url: must not hold",
        ),
        ({"url": "http://127.0.0.1/", "name": "mall"}, {"robot_id": "a"}, r"\[fleet\] url: must"),
        ({"url": "redis://127.0.0.1/0"}, {"robot_id": "a"}, r"\[fleet\] name: is required"),
        ({"url": "redis://127.0.0.1/0", "name": "a b"}, {"robot_id": "a"}, r"\[fleet\] name: "),
        ({"url": "redis://127.0.0.1/0", "name": "mall"}, {}, r"\[store\] robot_id: is required"),
        ({"url": "redis://127.0.0.1/0", "name": "m", "db": 1}, {}, r"\[fleet\] db: unknown key"),
    ],
)
def test_fleet_table_errors_name_the_key(
    fleet: dict[str, Any], store: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=r"^robot.toml: " + message) as caught:
        parse(fleet, **store)
    assert "secret" not in str(caught.value)


def test_a_fleet_table_is_read() -> None:
    cfg = parse({"url": "rediss://redis.mall:6380/2", "name": "mall-3f"}, robot_id="sota-2")
    assert (cfg.fleet_url, cfg.fleet_name, cfg.robot_id) == (
        "rediss://redis.mall:6380/2",
        "mall-3f",
        "sota-2",
    )
    assert parse_config({"store": {"path": "a.db"}}, base=".").fleet_url is None


def fleet_config(folder: Path, url: str, robot: str) -> Path:
    folder.mkdir()
    config = write_config(
        folder,
        None,
        **{
            'engine = "espeak"': 'engine = "none"',
            'robot_id = "sota-1"': f'robot_id = "{robot}"',
            "pulls_per_arm = 5 ": "pulls_per_arm = 1 ",
        },
    )
    config.write_text(
        config.read_text("utf-8") + f'\n[fleet]\nurl = "{url}"\nname = "mall-3f"\n', "utf-8"
    )
    return config


def session(seed: int, visitors: int) -> str:
    lines = []
    for i in range(visitors):
        rating = 7 if (i * 7 + seed) % 3 else 2
        lines.append(f"Where are the toilets?\nThank you!\n\n/rate {rating}\n")
    return "".join(lines)


def command(config: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config), *extra]


def test_two_run_processes_on_one_fleet_converge(redis_server: RedisServer, tmp_path: Path) -> None:
    """Two robots learn at once through the fleet: both ledgers end with the same posterior."""
    configs = {
        robot: fleet_config(tmp_path / robot, redis_server.url, robot)
        for robot in ("sota-1", "sota-2")
    }
    processes = [
        subprocess.Popen(
            command(config),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for config in configs.values()
    ]
    outputs = [p.communicate(session(i, 12), timeout=120) for i, p in enumerate(processes)]
    for process, (out, err) in zip(processes, outputs, strict=True):
        assert process.returncode == 0, err
        assert "served 12 encounters" in out
    rewarded = 0
    for robot in configs:
        rows = interactions(tmp_path / robot / "sota-mall.db")
        assert len(rows) == 12 and {row["robot_id"] for row in rows} == {robot}
        rewarded += sum(row["R_u"] is not None for row in rows)
    posteriors = []
    for robot in configs:
        store = tmp_path / robot / "sota-mall.db"
        with Learner.open(
            store, fleet=redis_server.url, fleet_name="mall-3f", robot_id=robot
        ) as learner:
            assert learner._attached[0].wait(timeout=20)  # caught up with the stream
            posteriors.append({a: (b.alpha, b.beta) for a, b in learner.posteriors().items()})
    assert rewarded == 24
    assert posteriors[0].keys() == posteriors[1].keys()
    for arm, (alpha, beta) in posteriors[0].items():
        assert posteriors[1][arm] == pytest.approx((alpha, beta)), arm
    # Every reward of both robots is in it, once: the prior's 12 plus 24 rewards.
    assert sum(a + b for a, b in posteriors[0].values()) == pytest.approx(12 + 24)


def test_the_console_status_page_shows_the_fleet(redis_server: RedisServer, tmp_path: Path) -> None:
    """run --console with [fleet]: /api/status lists the robots, lag and the fleet's posteriors."""
    pytest.importorskip("starlette")
    from speechbandit.console import DeviceRegistry, registry_path

    config = fleet_config(tmp_path / "sota-1", redis_server.url, "sota-1")
    token = DeviceRegistry(registry_path(tmp_path / "sota-1" / "sota-mall.db"), create=True).add(
        "desk", "operator"
    )
    process = subprocess.Popen(
        command(config, "--console", "127.0.0.1:0"),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert process.stdin is not None and process.stdout is not None
        seen = read_until(process.stdout, "created")
        url = re.search(r"= console on (http://\S+)", seen)
        assert url is not None, seen
        operator = Browser(url.group(1), token)
        page = operator.get("/status")
        assert 'id="fleet"' in page and 'id="fleet-robots"' in page
        process.stdin.write(session(0, 3).encode())
        process.stdin.flush()
        read_until(process.stdout, "R_u=")
        deadline = time.monotonic() + 60  # generous: a loaded machine is slow, a pass is not
        while True:
            fleet = json.loads(operator.get("/api/status"))["fleet"]
            robots = {r["robot"]: r for r in fleet.get("robots", [])}
            learnt = sum(p["alpha"] + p["beta"] for p in fleet["posteriors"].values())
            # The first entries may be cold-start pulls: wait until a reward is folded in too.
            if "sota-1" in robots and learnt > 12 and fleet["entries"] > 0:
                break
            assert time.monotonic() < deadline, fleet
            time.sleep(0.2)
        assert fleet["fleet"] == "mall-3f" and fleet["server"] == redis_server.url
        assert set(fleet["posteriors"]) == {"SC", "SD", "NC", "ND", "FC", "FD"}
        assert robots["sota-1"]["lag"] >= 0
        import redis

        client = redis.Redis.from_url(redis_server.url)  # a malformed heartbeat: no HTTP 500
        client.hset("speechbandit:fleet:mall-3f:robots", "evil", '{"time": "soon"}')
        client.close()
        fleet = json.loads(operator.get("/api/status"))["fleet"]
        assert [r["robot"] for r in fleet["robots"]] == ["sota-1"] and fleet["bad_heartbeats"] == 1
        redis_server.kill()  # Redis down: the page says so, the robot goes on
        fleet = json.loads(operator.get("/api/status"))["fleet"]
        assert fleet["fleet"] == "mall-3f" and "error" in fleet
        process.stdin.close()
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pipe in (process.stdout, process.stderr):
            if pipe is not None:
                pipe.close()


@pytest.mark.slow
def test_run_with_a_contextual_policy_in_a_fleet(redis_server: RedisServer, tmp_path: Path) -> None:
    """robot.toml kind = "logistic-thompson" with [fleet]: two robots serve and share one fold."""
    from speechbandit.fleet import FleetPolicy

    from .test_wire_context import CONTEXTUAL

    configs = {}
    for robot in ("sota-1", "sota-2"):
        folder = tmp_path / robot
        folder.mkdir()
        config = write_config(
            folder, None, **{**CONTEXTUAL, 'robot_id = "sota-1"': f'robot_id = "{robot}"'}
        )
        config.write_text(
            config.read_text("utf-8")
            + f'\n[context]\nask_direction = true\n\n[fleet]\nurl = "{redis_server.url}"\n'
            'name = "mall-3f"\n',
            "utf-8",
        )
        configs[robot] = config
    asking = "Where are the toilets?\nThank you!\n\n/rate 7\n"
    chatting = "Hello! What is your name?\nThank you!\n\n/rate 1\n"
    processes = [
        subprocess.Popen(
            command(config),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for config in configs.values()
    ]
    for process in processes:
        out, err = process.communicate((asking + chatting) * 2, timeout=300)
        assert process.returncode == 0, err
        assert "served 4 encounters" in out
    folds = []
    for robot in configs:
        store = tmp_path / robot / "sota-mall.db"
        assert [row["ask_direction"] for row in interactions(store)] == ["yes", "no"] * 2
        with Learner.open(
            store, fleet=redis_server.url, fleet_name="mall-3f", robot_id=robot
        ) as learner:
            assert learner._attached[0].wait(timeout=20)
            policy = learner.policy
            assert isinstance(policy, FleetPolicy)
            folds.append(json.dumps(policy.snapshot()["policy"]["state"], sort_keys=True))
            shared = policy.policy
            yes = shared.posterior("SC", {"ask_direction": "yes"}).probability  # type: ignore[attr-defined]
            no = shared.posterior("SC", {"ask_direction": "no"}).probability  # type: ignore[attr-defined]
            assert yes > no
    assert folds[0] == folds[1]
