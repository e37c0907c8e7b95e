"""Verbosity: replies from a language model or from templates, as concise or detailed as asked.

:class:`OpenAIResponder` (extra ``openai``) talks to GPT or to a local
OpenAI-compatible server (llama.cpp, Ollama, vLLM) and injects the study's
verbosity instruction on every turn; :class:`TemplateResponder` answers
route questions offline from a facility knowledge base.
"""

from __future__ import annotations

from ..._deprecated import renamed_names
from ...errors import (
    _renamed,
)
from .instructions import STUDY_INSTRUCTIONS, VerbosityInstructions
from .knowledge import (
    DEFAULT_PERSONAS,
    DEMO_MALL,
    DEMO_MALL_JA,
    PLACE_KINDS,
    SOTA_PERSONAS,
    FacilityKnowledge,
    Place,
    floor_name,
    system_context,
)
from .openai_responder import APIS, LOCAL_API_KEY, SYSTEM_ROLES, OpenAIResponder
from .responder import CHAT_ROLES, ChatRole, ChatTurn, Responder, check_history, check_user_text
from .template import TEMPLATE_VERBOSITIES, TemplateResponder

__all__ = [
    "APIS",
    "DEFAULT_PERSONAS",
    "DEMO_MALL",
    "DEMO_MALL_JA",
    "SOTA_PERSONAS",
    "PLACE_KINDS",
    "LOCAL_API_KEY",
    "CHAT_ROLES",
    "STUDY_INSTRUCTIONS",
    "SYSTEM_ROLES",
    "TEMPLATE_VERBOSITIES",
    "FacilityKnowledge",
    "OpenAIResponder",
    "Place",
    "Responder",
    "ChatRole",
    "TemplateResponder",
    "ChatTurn",
    "VerbosityInstructions",
    "check_history",
    "check_user_text",
    "floor_name",
    "system_context",
]

__getattr__ = renamed_names(
    __name__,
    globals(),
    {"Turn": "ChatTurn", "Role": "ChatRole", "ROLES": "CHAT_ROLES", "KINDS": "PLACE_KINDS"},
    then=_renamed(
        __name__,
        "EmptyResponseError",
        "InvalidHistoryError",
        "ResponderAuthError",
        "ResponderClosedError",
        "ResponderError",
        "ResponderRateLimitError",
        "ResponderRequestError",
        "ResponderTimeoutError",
        "ResponderUnavailableError",
        "UnknownVerbosityError",
    ),
)
