"""robot.toml ``[context]`` and the contextual ``[policy]`` kinds, through ``speechbandit run``."""

from __future__ import annotations

import http.cookiejar
import json
import re
import subprocess
import sys
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from speechbandit import LinUCB, LogisticThompson, StratifiedThompson
from speechbandit.context import PAPER_CONTEXT, ContextSpec
from speechbandit.ledger import Learner, interactions
from speechbandit.policies import ColdStart
from speechbandit.robot.config import ConfigError, MergedContext, load_config, parse_config

from .test_robot_run import read_until, run, write_config

CONTEXTUAL = {
    'kind = "thompson"': 'kind = "logistic-thompson"',
    "pulls_per_arm = 5 ": "pulls_per_arm = 0 ",
    'engine = "espeak"': 'engine = "none"',
}


def contextual_config(tmp_path: Path, context: str, **more: str) -> Path:
    config = write_config(tmp_path, None, **{**CONTEXTUAL, **more})
    config.write_text(config.read_text("utf-8") + "\n[context]\n" + context, "utf-8")
    return config


def parse(**tables: dict[str, Any]) -> Any:
    return parse_config({"store": {"path": "a.db"}, **tables}, base=".")


# -- the config ---------------------------------------------------------------------------------


def test_the_contextual_kinds_build_their_policies_with_the_table_s_options() -> None:
    logistic = parse(
        policy={"kind": "logistic-thompson", "prior_precision": 2, "covariance": "full", "seed": 3}
    ).policy()
    assert isinstance(logistic, ColdStart) and isinstance(logistic.policy, LogisticThompson)
    assert "prior_precision=2.0" in repr(logistic.policy) and "'full'" in repr(logistic.policy)
    stratified = parse(
        policy={"kind": "stratified-thompson", "by": ["crowd"], "strength": 10, "pulls_per_arm": 0}
    ).policy()
    assert isinstance(stratified, StratifiedThompson)
    linucb = parse(policy={"kind": "linucb", "alpha": 1.5, "pulls_per_arm": 0}).policy()
    assert isinstance(linucb, LinUCB) and "alpha=1.5" in repr(linucb)
    assert parse(policy={"kind": "linucb"}).context_spec == PAPER_CONTEXT


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ({"policy": {"kind": "linucb", "alphaa": 1}}, r"\[policy\] alphaa: unknown key"),
        (
            {"policy": {"kind": "thompson", "alpha": 1}},
            r"\[policy\] alpha: is an option of kind = 'linucb', not of kind = 'thompson'",
        ),
        (
            {"policy": {"kind": "linucb", "forgetting": 0.9}},
            r"\[policy\] forgetting: is an option of kind = 'logistic-thompson'",
        ),
        (
            {"policy": {"kind": "logistic-thompson", "prior_precision": 0}},
            r"\[policy\] prior_precision: must be",
        ),
        (
            {"policy": {"kind": "logistic-thompson", "covariance": "dense"}},
            r"\[policy\] covariance: must be one of diagonal, full",
        ),
        (
            {"policy": {"kind": "stratified-thompson", "by": ["mood"]}},
            r"\[policy\] by: 'mood' is not a categorical context variable",
        ),
        (
            {"policy": {"kind": "stratified-thompson", "prior": [1]}},
            r"\[policy\] prior: must be \[alpha, beta\]",
        ),
        ({"context": {"operatr": True}}, r"\[context\] operatr: unknown key"),
        ({"context": {"operator": ["mood"]}}, r"\[context\] operator: 'mood' is not"),
        ({"context": {"ask_direction": "yes"}}, r"\[context\] ask_direction: must be bool"),
        (
            {"context": {"ask_direction": True, "variables": {"crowd": ["no", "yes"]}}},
            r"\[context\] ask_direction: needs a variable ask_direction",
        ),
        (
            {"context": {"variables": {"crowd": ["no"]}}},
            r"\[context\] variables.crowd: must be a list of two or more levels",
        ),
    ],
)
def test_bad_context_and_policy_keys_name_the_file_table_and_key(
    tables: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=r"^robot.toml: " + message):
        parse(**tables)


def test_a_declared_spec_feeds_the_policy_and_the_operator_s_levels() -> None:
    cfg = parse(
        policy={"kind": "logistic-thompson", "pulls_per_arm": 0},
        context={
            "operator": ["noise"],
            "variables": {"noise": ["quiet", "loud"], "people": {"center": 2, "scale": 4}},
        },
    )
    assert cfg.context_spec == ContextSpec(
        {"noise": ("quiet", "loud"), "people": cfg.context_spec.variable("people")}
    )
    assert cfg.operator_variables() == {"noise": ("quiet", "loud")}
    assert cfg.policy().spec == cfg.context_spec


def test_merged_sources_later_wins_and_the_spec_filters() -> None:
    class Fixed:
        def __init__(self, values: dict[str, object]) -> None:
            self.values = values

        def context(self, utterance: str | None = None) -> dict[str, object]:
            return self.values

    merged = MergedContext(
        [Fixed({"crowd": "yes", "group": "single"}), Fixed({"crowd": "no", "mood": "x"})]
    )
    assert merged.context(None) == {"crowd": "no", "group": "single"}
    with pytest.raises(Exception, match="ContextSource"):
        MergedContext([object()])


def test_operator_context_without_the_console_is_refused_before_any_store(tmp_path: Path) -> None:
    config = contextual_config(tmp_path, "operator = true\n")
    done = run(config, "hello\n\n")
    assert done.returncode == 1
    assert "[context] operator: the operator sets the context" in done.stderr
    assert not (tmp_path / "sota-mall.db").exists()


# -- run with the detector ----------------------------------------------------------------------


def test_run_learns_from_the_ask_direction_detector(tmp_path: Path) -> None:
    """Route questions rated 7, chat rated 1: decisions carry ask_direction; the policy learns."""
    config = contextual_config(tmp_path, "ask_direction = true\n")
    asking = "Where are the toilets?\nThank you!\n\n/rate 7\n"
    chatting = "Hello! What is your name?\nThank you!\n\n/rate 1\n"
    done = run(config, (asking + chatting) * 8)
    assert done.returncode == 0, done.stderr
    rows = interactions(tmp_path / "sota-mall.db")
    assert len(rows) == 16
    assert [row["ask_direction"] for row in rows] == ["yes", "no"] * 8
    assert [row["R_u"] for row in rows] == [1.0, 0.0] * 8
    with Learner.open(tmp_path / "sota-mall.db", readonly=True) as learner:
        policy = learner.policy
        assert isinstance(policy, LogisticThompson)
        decision = learner.decision(learner.decision_ids()[0])
        assert decision.context == {"ask_direction": "yes"}
        for arm in ("SC", "SD", "NC", "ND", "FC", "FD"):
            yes = policy.posterior(arm, {"ask_direction": "yes"}).probability
            no = policy.posterior(arm, {"ask_direction": "no"}).probability
            assert yes > no + 0.05, (arm, yes, no)


# -- run --console: the operator sets crowd and group -------------------------------------------


class Browser:
    """A logged-in device over real HTTP (cookies kept), like the page's own fetches."""

    def __init__(self, base: str, token: str) -> None:
        self.base = base
        jar = http.cookiejar.CookieJar()
        self.opener = urllib.request.build_opener(urllib.request.HTTPCookieProcessor(jar))
        assert self.post("/login", {"token": token})[0] == 200

    def get(self, path: str) -> str:
        with self.opener.open(self.base + path, timeout=20) as response:
            return str(response.read().decode())

    def post(self, path: str, form: dict[str, str]) -> tuple[int, str]:
        data = urllib.parse.urlencode(form).encode()
        request = urllib.request.Request(self.base + path, data=data, headers={"Origin": self.base})
        with self.opener.open(request, timeout=20) as response:
            return response.status, response.read().decode()

    def csrf(self, page: str) -> str:
        found = re.search(r'name="csrf" content="([0-9a-f]+)"', self.get(page))
        assert found is not None
        return found.group(1)


def test_run_console_operator_page_sets_the_next_decision_s_context(tmp_path: Path) -> None:
    pytest.importorskip("starlette")
    from speechbandit.console import DeviceRegistry, registry_path

    config = contextual_config(tmp_path, "operator = true\nask_direction = true\n")
    token = DeviceRegistry(registry_path(tmp_path / "sota-mall.db"), create=True).add(
        "desk", "operator"
    )
    process = subprocess.Popen(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config)]
        + ["--console", "127.0.0.1:0"],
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
        csrf = operator.csrf("/status")
        state = json.loads(operator.get("/api/context"))
        assert state["variables"] == {"crowd": ["no", "yes"], "group": ["group", "single"]}
        status, _ = operator.post("/api/context", {"crowd": "yes", "group": "single", "csrf": csrf})
        assert status == 200
        process.stdin.write(b"Where is the station?\nThank you!\n\n")
        process.stdin.flush()
        read_until(process.stdout, " closed: ")
        status, _ = operator.post("/api/context", {"crowd": "no", "group": "", "csrf": csrf})
        assert status == 200
        process.stdin.write(b"Hello!\nBye!\n\n")
        process.stdin.flush()
        read_until(process.stdout, " closed: ")
        process.stdin.close()
        assert process.wait(timeout=20) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pipe in (process.stdout, process.stderr):
            if pipe is not None:
                pipe.close()
    first, second = interactions(tmp_path / "sota-mall.db")
    assert (first["crowd"], first["group"], first["ask_direction"]) == ("yes", "single", "yes")
    assert (second["crowd"], second["group"], second["ask_direction"]) == ("no", None, "no")
    assert load_config(config).context_operator == ("crowd", "group")


def test_docs_robot_md_context_and_fleet_blocks_load_and_its_table_lists_each_kind_s_options(
    tmp_path: Path,
) -> None:
    """docs/robot.md's [context] and [fleet] examples parse; its options table is the code's."""
    import tomllib

    from speechbandit.robot.config import CONTEXTUAL_KINDS

    docs = (Path(__file__).resolve().parent.parent / "docs" / "robot.md").read_text("utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", docs, re.S)
    context = next(b for b in blocks if "[context]" in b)
    data = tomllib.loads(context)
    cfg = parse_config({**data, "store": {"path": "a.db"}}, base=tmp_path)
    assert cfg.policy_kind == "logistic-thompson" and cfg.context_ask_direction
    assert cfg.context_operator == ("crowd", "group")
    fleet = tomllib.loads(next(b for b in blocks if "[fleet]" in b))
    fleet["store"]["path"] = "a.db"
    assert parse_config(fleet, base=tmp_path).fleet_name == "mall-3f"
    for kind, keys in CONTEXTUAL_KINDS.items():
        row = re.search(rf"^\| `{kind}` \| (.*) \|$", docs, re.M)
        assert row is not None, kind
        assert set(re.findall(r"(?:^|, )`(\w+)`", row.group(1))) == set(keys), kind
