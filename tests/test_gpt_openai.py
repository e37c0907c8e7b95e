"""OpenAIResponder: the real openai client against a loopback OpenAI-compatible server."""

from __future__ import annotations

import os
import socket
import sys
from collections.abc import Iterator
from typing import Any

import pytest

from speechbandit import InvalidArgumentError, MissingExtraError
from speechbandit.adapters.gpt import (
    DEMO_MALL,
    STUDY_INSTRUCTIONS,
    Responder,
    VerbosityInstructions,
)
from speechbandit.errors import (
    AdapterError,
    AuthError,
    ClosedError,
    ProtocolError,
    RequestRejectedError,
    UnavailableError,
    UnknownNameError,
)
from speechbandit.testing.http import StubReply, StubRequest, StubServer

try:
    import openai  # noqa: F401
except ImportError:
    # CI must run these against the real client, so there a missing extra fails.
    if os.environ.get("CI"):
        raise
    pytest.skip("openai is not installed", allow_module_level=True)

from speechbandit.adapters.gpt import OpenAIResponder  # noqa: E402

CONCISE = STUDY_INSTRUCTIONS["en"]["concise"]
DETAILED = STUDY_INSTRUCTIONS["en"]["detailed"]
# Each injected fault: ("status", code) answers with that HTTP status (and a
# 1 ms Retry-After, so client retries stay fast), ("sleep", seconds) stalls,
# ("json", payload) answers 200 with that body.
Fault = tuple[str, Any]


class FakeOpenAIServer:
    """Enough of /v1/chat/completions and /v1/responses to answer, recording every request.

    Served by the shared loopback stub (speechbandit.testing.http.StubServer).
    """

    def __init__(self) -> None:
        self.requests: list[dict[str, Any]] = []
        self.faults: list[Fault] = []
        self.stub = StubServer(self.respond)
        self.base_url = self.stub.url("/v1")

    def respond(self, request: StubRequest) -> StubReply:
        body = request.body
        self.requests.append(
            {"path": request.path, "body": body, "auth": request.headers.get("Authorization")}
        )
        kind, value = self.faults.pop(0) if self.faults else ("ok", None)
        if kind == "status":
            payload: Any = {"error": {"message": f"injected {value}", "type": "test"}}
            return StubReply(value, payload, {"retry-after-ms": "1"})
        if kind == "json":
            return StubReply(200, value)
        delay = value if kind == "sleep" else 0.0
        if request.path == "/v1/chat/completions":
            return StubReply(200, self.chat_reply(body), delay=delay)
        if request.path == "/v1/responses":
            return StubReply(200, self.responses_reply(body), delay=delay)
        return StubReply(404, {"error": {"message": f"no route {request.path}"}})

    def reply_text(self) -> str:
        return f"reply {len(self.requests)}"

    def chat_reply(self, body: dict[str, Any]) -> dict[str, Any]:
        return {
            "id": f"chatcmpl-{len(self.requests)}",
            "object": "chat.completion",
            "created": 0,
            "model": body["model"],
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": f"  {self.reply_text()}\n"},
                    "finish_reason": "stop",
                }
            ],
        }

    def responses_reply(self, body: dict[str, Any]) -> dict[str, Any]:
        return {
            "id": f"resp_{len(self.requests)}",
            "object": "response",
            "created_at": 0,
            "model": body["model"],
            "status": "completed",
            "parallel_tool_calls": False,
            "tool_choice": "auto",
            "tools": [],
            "output": [
                {
                    "type": "message",
                    "id": "msg_1",
                    "role": "assistant",
                    "status": "completed",
                    "content": [
                        {"type": "output_text", "text": self.reply_text(), "annotations": []}
                    ],
                }
            ],
        }

    def close(self) -> None:
        self.stub.close()


@pytest.fixture
def server(monkeypatch: pytest.MonkeyPatch) -> Iterator[FakeOpenAIServer]:
    for name in ("OPENAI_API_KEY", "OPENAI_BASE_URL", "OPENAI_ORG_ID", "OPENAI_PROJECT_ID"):
        monkeypatch.delenv(name, raising=False)
    fake = FakeOpenAIServer()
    yield fake
    fake.close()


def converse(responder: OpenAIResponder, verbosities: list[str]) -> list[str]:
    """Three visitor turns, the robot's replies fed back as history."""
    history: list[tuple[str, str]] = []
    replies = []
    for text, verbosity in zip(
        ["Hello!", "Where is the bookshop?", "Thank you, bye!"], verbosities, strict=True
    ):
        reply = responder.respond(history, text, verbosity=verbosity)  # type: ignore[arg-type]
        history += [("user", text), ("assistant", reply)]
        replies.append(reply)
    return replies


@pytest.mark.parametrize("role", ["system", "developer"])
def test_chat_instruction_is_in_every_request_in_the_configured_role(
    server: FakeOpenAIServer, role: str
) -> None:
    """Each chat turn's first message, in role, ends with that turn's verbosity instruction."""
    with OpenAIResponder("local-model", base_url=server.base_url, role=role) as responder:
        assert isinstance(responder, Responder)
        replies = converse(responder, ["concise", "detailed", "concise"])
    assert replies == ["reply 1", "reply 2", "reply 3"]
    assert [r["path"] for r in server.requests] == ["/v1/chat/completions"] * 3
    for turn, (request, instruction) in enumerate(
        zip(server.requests, [CONCISE, DETAILED, CONCISE], strict=True)
    ):
        messages = request["body"]["messages"]
        assert request["body"]["model"] == "local-model"
        assert messages[0]["role"] == role
        assert messages[0]["content"].endswith(instruction)
        assert (
            "guide robot at Sakura Mall" in messages[0]["content"]
            and "Bookshop" in messages[0]["content"]
        )
        other = DETAILED if instruction == CONCISE else CONCISE
        assert all(other not in m["content"] for m in messages)
        assert [m["role"] for m in messages[1:]] == ["user", "assistant"] * turn + ["user"]
        assert sum(m["role"] in ("system", "developer") for m in messages) == 1
    assert server.requests[2]["body"]["messages"][1:] == [
        {"role": "user", "content": "Hello!"},
        {"role": "assistant", "content": "reply 1"},
        {"role": "user", "content": "Where is the bookshop?"},
        {"role": "assistant", "content": "reply 2"},
        {"role": "user", "content": "Thank you, bye!"},
    ]


def test_responses_api_sends_the_instruction_as_instructions(server: FakeOpenAIServer) -> None:
    """With api='responses' every turn's instructions end with its verbosity instruction."""
    with OpenAIResponder("gpt-test", base_url=server.base_url, api="responses") as responder:
        assert converse(responder, ["detailed", "detailed", "concise"]) == [
            "reply 1",
            "reply 2",
            "reply 3",
        ]
    assert [r["path"] for r in server.requests] == ["/v1/responses"] * 3
    for request, instruction in zip(server.requests, [DETAILED, DETAILED, CONCISE], strict=True):
        body = request["body"]
        assert body["instructions"].endswith(instruction)
        assert "messages" not in body
        assert all(item["role"] in ("user", "assistant") for item in body["input"])
        assert body["input"][-1]["role"] == "user"
    assert [i["content"] for i in server.requests[1]["body"]["input"]] == [
        "Hello!",
        "reply 1",
        "Where is the bookshop?",
    ]


def test_japanese_instructions_and_persona(server: FakeOpenAIServer) -> None:
    """language='ja' sends the Japanese persona and instruction."""
    with OpenAIResponder("m", base_url=server.base_url, language="ja", temperature=0.3) as r:
        r.respond([], "トイレはどこですか?", verbosity="concise")
    body = server.requests[0]["body"]
    system = body["messages"][0]["content"]
    assert system.startswith("あなたはSakura Mallの案内ロボット")
    assert system.endswith(STUDY_INSTRUCTIONS["ja"]["concise"])
    assert body["temperature"] == 0.3


def test_local_server_gets_a_placeholder_key_and_given_keys_are_sent(
    server: FakeOpenAIServer,
) -> None:
    """Without a key a base_url server gets LOCAL_API_KEY; a given key is sent as Bearer."""
    with OpenAIResponder("m", base_url=server.base_url) as responder:
        responder.respond([], "hi", verbosity="concise")
    with OpenAIResponder("m", base_url=server.base_url, api_key="sk-test") as responder:
        responder.respond([], "hi", verbosity="concise")
    assert [r["auth"] for r in server.requests] == ["Bearer no-key-required", "Bearer sk-test"]


def test_no_key_and_no_base_url_is_an_auth_error(server: FakeOpenAIServer) -> None:
    """Talking to OpenAI itself without any API key raises AuthError at once."""
    with pytest.raises(AuthError, match="OPENAI_API_KEY"):
        OpenAIResponder("gpt-4o-mini")


@pytest.mark.parametrize("api", ["chat", "responses"])
def test_server_errors_are_retried_a_bounded_number_of_times(
    server: FakeOpenAIServer, api: str
) -> None:
    """500 and 429 are retried up to max_retries; then the mapped error is raised."""
    responder = OpenAIResponder("m", base_url=server.base_url, api=api, max_retries=2)
    server.faults += [("status", 500), ("status", 429)]
    assert responder.respond([], "hi", verbosity="concise") == "reply 3"
    assert len(server.requests) == 3
    server.requests.clear()
    server.faults += [("status", 503)] * 3
    with pytest.raises(UnavailableError, match="503") as info:
        responder.respond([], "hi", verbosity="concise")
    assert info.value.status_code == 503 and len(server.requests) == 3
    server.requests.clear()
    server.faults += [("status", 429)] * 3
    with pytest.raises(UnavailableError, match="injected 429"):
        responder.respond([], "hi", verbosity="concise")
    assert len(server.requests) == 3
    responder.close()


@pytest.mark.parametrize(
    ("status", "error"),
    [
        (400, RequestRejectedError),
        (404, RequestRejectedError),
        (401, AuthError),
        (403, AuthError),
    ],
)
def test_client_errors_map_without_retry(
    server: FakeOpenAIServer, status: int, error: type[AdapterError]
) -> None:
    """4xx errors map to our types with the status code, and are not retried."""
    server.faults.append(("status", status))
    with OpenAIResponder("m", base_url=server.base_url, max_retries=3) as responder:
        with pytest.raises(error) as info:
            responder.respond([], "hi", verbosity="detailed")
    assert info.value.status_code == status and len(server.requests) == 1


def test_timeouts_are_bounded_and_mapped(server: FakeOpenAIServer) -> None:
    """A stalled server is given timeout x (max_retries + 1), then UnavailableError."""
    server.faults += [("sleep", 5.0), ("sleep", 5.0)]
    with OpenAIResponder("m", base_url=server.base_url, timeout=0.2, max_retries=1) as responder:
        with pytest.raises(UnavailableError, match="in time"):
            responder.respond([], "hi", verbosity="concise")
    assert len(server.requests) == 2
    assert isinstance(UnavailableError("x", component="responder"), UnavailableError)


def test_unreachable_server_is_unavailable() -> None:
    """A closed port raises UnavailableError (after max_retries attempts)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with OpenAIResponder("m", base_url=f"http://127.0.0.1:{port}/v1", max_retries=0) as r:
        with pytest.raises(UnavailableError, match="cannot reach"):
            r.respond([], "hi", verbosity="concise")


@pytest.mark.parametrize(
    "payload",
    [
        {"id": "x", "object": "chat.completion", "created": 0, "model": "m", "choices": []},
        {
            "id": "x",
            "object": "chat.completion",
            "created": 0,
            "model": "m",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": None}}],
        },
        {
            "id": "x",
            "object": "chat.completion",
            "created": 0,
            "model": "m",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": "  "}}],
        },
    ],
)
def test_empty_or_missing_answers_raise(server: FakeOpenAIServer, payload: dict[str, Any]) -> None:
    """No choices, a null content or blank text raise a AdapterError, never return ''."""
    server.faults.append(("json", payload))
    with OpenAIResponder("m", base_url=server.base_url) as responder:
        with pytest.raises(AdapterError):
            responder.respond([], "hi", verbosity="concise")


def test_empty_responses_output_raises(server: FakeOpenAIServer) -> None:
    """A Responses answer without output text raises ProtocolError."""
    reply = server.responses_reply({"model": "m"})
    reply["output"] = []
    server.faults.append(("json", reply))
    with OpenAIResponder("m", base_url=server.base_url, api="responses") as responder:
        with pytest.raises(ProtocolError):
            responder.respond([], "hi", verbosity="concise")


def test_bad_calls_are_refused_before_sending(server: FakeOpenAIServer) -> None:
    """Bad history, text or verbosity raise before a request; the responder still works."""
    responder = OpenAIResponder("m", base_url=server.base_url)
    for history in ("hi", [("robot", "hi")], [("user",)], [("user", "")], [("user", 3)], None):
        with pytest.raises(InvalidArgumentError):
            responder.respond(history, "hi", verbosity="concise")  # type: ignore[arg-type]
    with pytest.raises(UnknownNameError, match="concise, detailed"):
        responder.respond([], "hi", verbosity="medium")
    for text in ("", "   ", None):
        with pytest.raises(InvalidArgumentError):
            responder.respond([], text, verbosity="concise")  # type: ignore[arg-type]
    assert server.requests == []
    assert responder.respond([], "hi", verbosity="concise") == "reply 1"
    responder.close()
    responder.close()
    with pytest.raises(ClosedError):
        responder.respond([], "hi", verbosity="concise")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"model": ""},
        {"base_url": "127.0.0.1:8080"},
        {"api": "completions"},
        {"role": "assistant"},
        {"timeout": 0},
        {"timeout": float("inf")},
        {"max_retries": -1},
        {"max_retries": 11},
        {"max_retries": 1.5},
        {"temperature": 2.5},
        {"language": "fr"},
        {"persona": ""},
        {"instructions": {"concise": "Be brief."}},
        {"knowledge": "Sakura Mall"},
        {"api_key": ""},
    ],
)
def test_bad_options_are_refused(server: FakeOpenAIServer, kwargs: dict[str, Any]) -> None:
    """Each invalid constructor argument raises InvalidArgumentError naming it."""
    options: dict[str, Any] = {"model": "m", "base_url": server.base_url, **kwargs}
    with pytest.raises(InvalidArgumentError):
        OpenAIResponder(options.pop("model"), **options)


def test_custom_instructions_and_knowledge_are_sent(server: FakeOpenAIServer) -> None:
    """Configured instruction texts (any levels) and the knowledge base reach the request."""
    texts = VerbosityInstructions({"terse": "One sentence only.", "chatty": "Chat."}, language="x")
    with OpenAIResponder(
        "m", base_url=server.base_url, instructions=texts, persona="You guide {facility}."
    ) as responder:
        responder.respond([], "hi", verbosity="terse")
    system = server.requests[0]["body"]["messages"][0]["content"]
    assert system.startswith("You guide Sakura Mall.")
    assert DEMO_MALL.as_text() in system and system.endswith("One sentence only.")


def test_missing_extra_names_openai(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without the openai package, OpenAIResponder names the 'openai' extra."""
    monkeypatch.setitem(sys.modules, "openai", None)
    with pytest.raises(MissingExtraError, match=r"pip install '\.\[openai\]'"):
        OpenAIResponder("m", base_url="http://127.0.0.1:1/v1")
