"""Verbosity: replies from a language model or from templates, as concise or detailed as asked.

:class:`OpenAIResponder` (extra ``openai``) talks to GPT or to a local
OpenAI-compatible server (llama.cpp, Ollama, vLLM) and injects the study's
verbosity instruction on every turn; :class:`TemplateResponder` answers
route questions offline from a facility knowledge base.
"""

from __future__ import annotations

from ...errors import (
    _renamed,
)
from .instructions import STUDY_INSTRUCTIONS, VerbosityInstructions
from .knowledge import (
    DEFAULT_PERSONAS,
    DEMO_MALL,
    DEMO_MALL_JA,
    KINDS,
    SOTA_PERSONAS,
    FacilityKnowledge,
    Place,
    floor_name,
    system_context,
)
from .openai_responder import APIS, LOCAL_API_KEY, SYSTEM_ROLES, OpenAIResponder
from .responder import ROLES, Responder, Role, Turn, check_history, check_user_text
from .template import TEMPLATE_VERBOSITIES, TemplateResponder

__all__ = [
    "APIS",
    "DEFAULT_PERSONAS",
    "DEMO_MALL",
    "DEMO_MALL_JA",
    "SOTA_PERSONAS",
    "KINDS",
    "LOCAL_API_KEY",
    "ROLES",
    "STUDY_INSTRUCTIONS",
    "SYSTEM_ROLES",
    "TEMPLATE_VERBOSITIES",
    "FacilityKnowledge",
    "OpenAIResponder",
    "Place",
    "Responder",
    "Role",
    "TemplateResponder",
    "Turn",
    "VerbosityInstructions",
    "check_history",
    "check_user_text",
    "floor_name",
    "system_context",
]

__getattr__ = _renamed(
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
)
