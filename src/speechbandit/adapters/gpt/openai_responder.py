"""OpenAIResponder: replies from GPT, or any OpenAI-compatible server, at a verbosity."""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType
from typing import Any, Final

from ..._extras import require
from ...checks import number
from ...closable import Closable
from ...errors import (
    AdapterError,
    AuthError,
    ClosedError,
    InvalidArgumentError,
    ProtocolError,
    RequestRejectedError,
    UnavailableError,
)
from .instructions import VerbosityInstructions
from .knowledge import DEFAULT_PERSONAS, DEMO_MALL, FacilityKnowledge, system_context
from .responder import ChatTurn, check_history, check_user_text

__all__ = ["APIS", "LOCAL_API_KEY", "OpenAIResponder", "SYSTEM_ROLES"]

#: ``"chat"`` is Chat Completions (every OpenAI-compatible server has it),
#: ``"responses"`` the Responses API.
APIS: Final = ("chat", "responses")
#: The role of the system context in Chat Completions. Some local servers
#: reject ``"developer"``, so ``"system"`` is the default.
SYSTEM_ROLES: Final = ("system", "developer")
#: The key sent to a ``base_url`` server when none is given: local servers
#: (llama.cpp, Ollama, vLLM) ignore it, but the client needs one.
LOCAL_API_KEY: Final = "no-key-required"


_TIMEOUT = number(low=0, low_open=True, high=86400)
_RETRIES = number(integer=True, low=0, high=10)
_TEMPERATURE = number(low=0, high=2)


class OpenAIResponder(Closable):
    """A :class:`~speechbandit.adapters.gpt.Responder` using the official ``openai`` client.

    Every request carries one system text: the persona, the facility
    knowledge base and, last, the verbosity instruction of this turn. It is
    the first message (in ``role``) for Chat Completions, or the request's
    ``instructions`` for the Responses API.

    Parameters
    ----------
    model : str
        The model name (``"gpt-4o-mini"``; for a local server, the name it serves).
    base_url : str, optional
        An OpenAI-compatible server, e.g. ``"http://127.0.0.1:8080/v1"``
        (llama.cpp), ``"http://127.0.0.1:11434/v1"`` (Ollama). Default: OpenAI.
    api_key : str, optional
        Default: ``OPENAI_API_KEY``; with ``base_url`` and no key, :data:`LOCAL_API_KEY`.
    api : {"chat", "responses"}, default "chat"
        Chat Completions or the Responses API.
    role : {"system", "developer"}, default "system"
        The role of the system text in Chat Completions.
    timeout : float, default 20.0
        Seconds per attempt.
    max_retries : int, default 2
        Extra attempts after connection errors, timeouts, 429 and 5xx (the
        client's own backoff, honouring ``Retry-After``), at most 10.
    language : str, default "en"
        Picks the built-in instructions and persona (``"en"`` or ``"ja"``).
    instructions : VerbosityInstructions, optional
        Instruction per verbosity; default the study's texts for ``language``.
    persona : str, optional
        Who the robot is; ``{facility}`` becomes the facility's name.
        Default: :data:`DEFAULT_PERSONAS` for ``language``.
    knowledge : FacilityKnowledge, default DEMO_MALL
        The facility the robot guides visitors through.
    temperature : float, optional
        Sampling temperature in [0, 2]; by default the server's.

    Examples
    --------
    The request for one turn, without sending it (``docs/adapters-gpt.md``
    runs one against a server):

    >>> from speechbandit.adapters.gpt import OpenAIResponder
    >>> responder = OpenAIResponder("local-model", base_url="http://127.0.0.1:8080/v1")
    >>> request = responder.build_request([], "Where are the toilets?", verbosity="concise")
    >>> [message["role"] for message in request["messages"]]
    ['system', 'user']
    >>> request["messages"][0]["content"].endswith("avoid unnecessary elaboration.")
    True
    >>> responder.close()
    """

    def __init__(
        self,
        model: str,
        *,
        base_url: str | None = None,
        api_key: str | None = None,
        api: str = "chat",
        role: str = "system",
        timeout: float = 20.0,
        max_retries: int = 2,
        language: str = "en",
        instructions: VerbosityInstructions | None = None,
        persona: str | None = None,
        knowledge: FacilityKnowledge = DEMO_MALL,
        temperature: float | None = None,
    ) -> None:
        if not isinstance(model, str) or not model.strip():
            raise InvalidArgumentError(f"model must be a model name, got {model!r}")
        if base_url is not None and (
            not isinstance(base_url, str) or not base_url.startswith(("http://", "https://"))
        ):
            raise InvalidArgumentError(f"base_url must be an http(s) URL, got {base_url!r}")
        if api_key is not None and (not isinstance(api_key, str) or not api_key.strip()):
            raise InvalidArgumentError("api_key must be a non-empty string or None")
        if api not in APIS:
            raise InvalidArgumentError(f"api must be 'chat' or 'responses', got {api!r}")
        if role not in SYSTEM_ROLES:
            raise InvalidArgumentError(f"role must be 'system' or 'developer', got {role!r}")
        timeout = _TIMEOUT("timeout", timeout)
        max_retries = int(_RETRIES("max_retries", max_retries))
        if instructions is None:
            instructions = VerbosityInstructions(language=language)
        elif not isinstance(instructions, VerbosityInstructions):
            raise InvalidArgumentError(
                f"instructions must be VerbosityInstructions, got {type(instructions).__name__}"
            )
        if persona is None:
            if language not in DEFAULT_PERSONAS:
                raise InvalidArgumentError(
                    f"no built-in persona for language {language!r}; pass persona"
                )
            persona = DEFAULT_PERSONAS[language]
        elif not isinstance(persona, str) or not persona.strip():
            raise InvalidArgumentError("persona must be a non-empty string")
        if not isinstance(knowledge, FacilityKnowledge):
            raise InvalidArgumentError(
                f"knowledge must be a FacilityKnowledge, got {type(knowledge).__name__}"
            )
        if temperature is not None:
            temperature = _TEMPERATURE("temperature", temperature)
        self.model = model
        self.base_url = base_url
        self.api = api
        self.role = role
        self.timeout = float(timeout)
        self.max_retries = max_retries
        self.language = language
        self.instructions = instructions
        self.persona = persona
        self.knowledge = knowledge
        self.temperature = temperature
        self._openai = require("openai", "openai")
        key = api_key if api_key is not None else os.environ.get("OPENAI_API_KEY")
        if key is None and base_url is not None:
            key = LOCAL_API_KEY
        if key is None:
            raise AuthError(
                "no API key: pass api_key or set OPENAI_API_KEY (or base_url for a local server)",
                component="responder",
            )
        options: dict[str, Any] = {"api_key": key, "timeout": self.timeout}
        if base_url is not None:
            options["base_url"] = base_url
        try:
            self._client = self._openai.OpenAI(max_retries=max_retries, **options)
        except self._openai.OpenAIError as exc:
            raise _map_error(self._openai, exc) from exc
        self._closed = False

    def __repr__(self) -> str:
        return (
            f"OpenAIResponder({self.model!r}, base_url={self.base_url!r}, api={self.api!r}, "
            f"role={self.role!r})"
        )

    def close(self) -> None:
        """Close the HTTP client; later :meth:`respond` calls raise ClosedError."""
        if not self._closed:
            self._closed = True
            self._client.close()

    def system_text(self, verbosity: str) -> str:
        """Persona, knowledge base and the instruction for ``verbosity``, as sent."""
        return system_context(self.persona, self.knowledge, self.instructions[verbosity])

    def build_request(
        self, history: Sequence[ChatTurn], user_text: str, *, verbosity: str
    ) -> dict[str, Any]:
        """The keyword arguments of the ``create`` call :meth:`respond` makes."""
        turns = check_history(history)
        user_text = check_user_text(user_text)
        system = self.system_text(verbosity)
        conversation: list[dict[str, str]] = [{"role": r, "content": t} for r, t in turns]
        conversation.append({"role": "user", "content": user_text})
        request: dict[str, Any] = {"model": self.model}
        if self.api == "chat":
            request["messages"] = [{"role": self.role, "content": system}, *conversation]
        else:
            request["instructions"] = system
            request["input"] = conversation
        if self.temperature is not None:
            request["temperature"] = self.temperature
        return request

    def respond(self, history: Sequence[ChatTurn], user_text: str, *, verbosity: str) -> str:
        """The model's reply to ``user_text`` after ``history``, as ``verbosity`` asks."""
        if self._closed:
            raise ClosedError("this OpenAIResponder is closed", component="responder")
        request = self.build_request(history, user_text, verbosity=verbosity)
        try:
            if self.api == "chat":
                completion = self._client.chat.completions.create(**request)
                text = _chat_text(completion)
            else:
                text = _responses_text(self._client.responses.create(**request))
        except self._openai.OpenAIError as exc:
            raise _map_error(self._openai, exc) from exc
        if not text.strip():
            raise ProtocolError(f"{self.model} answered with no text", component="responder")
        return text.strip()


def _chat_text(completion: Any) -> str:
    try:
        content = completion.choices[0].message.content
    except (AttributeError, IndexError, TypeError) as exc:
        raise AdapterError(f"malformed chat completion: {exc}", component="responder") from exc
    return content if isinstance(content, str) else ""


def _responses_text(response: Any) -> str:
    try:
        text = response.output_text
    except (AttributeError, TypeError) as exc:
        raise AdapterError(f"malformed response: {exc}", component="responder") from exc
    return text if isinstance(text, str) else ""


def _map_error(openai: ModuleType, exc: Exception) -> AdapterError:
    """Our error for an ``openai`` client error."""
    status = getattr(exc, "status_code", None)
    detail = getattr(exc, "message", None) or str(exc)
    if isinstance(exc, openai.APITimeoutError):
        return UnavailableError(
            f"the server did not answer in time: {detail}", component="responder"
        )
    if isinstance(exc, openai.APIConnectionError):
        return UnavailableError(f"cannot reach the server: {detail}", component="responder")
    if isinstance(exc, openai.RateLimitError):
        return UnavailableError(
            f"rate limited (429): {detail}", status_code=status, component="responder"
        )
    if isinstance(exc, (openai.AuthenticationError, openai.PermissionDeniedError)):
        return AuthError(
            f"the API key was refused ({status}): {detail}",
            status_code=status,
            component="responder",
        )
    if isinstance(exc, openai.APIStatusError):
        if status is not None and status >= 500:
            return UnavailableError(
                f"the server failed ({status}): {detail}", status_code=status, component="responder"
            )
        return RequestRejectedError(
            f"the server refused the request ({status}): {detail}",
            status_code=status,
            component="responder",
        )
    if "api_key" in detail:
        return AuthError(detail, component="responder")
    return AdapterError(
        f"the OpenAI client failed: {detail}", status_code=status, component="responder"
    )
