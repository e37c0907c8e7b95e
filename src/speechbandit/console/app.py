"""The console as an ASGI app (Starlette): pages, login, and the JSON endpoints.

Routes
------
``GET /login``, ``POST /login`` (form ``token``), ``POST /logout``;
``GET /tablet`` (role tablet), ``/observe`` (observer), ``/status`` (operator);
``GET /api/encounter`` (tablet, observer), ``POST /api/rate`` (tablet: ``decision``,
``rating``, ``csrf``), ``POST /api/vote`` (observer: ``decision``, ``vote`` =
success|failure, ``csrf``), ``GET /api/status`` (operator); ``/static/...``.

Every request is rate limited per IP address, every POST also per device
and every login attempt per IP; every one is audited. A POST must come from
the console's own origin (``Origin`` / ``Sec-Fetch-Site``) and, once logged
in, carry the session's CSRF token. Bodies are URL-encoded forms of at most
4 KiB.
"""

from __future__ import annotations

import html
import importlib.resources
import time
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qsl

import attrs

from .._extras import require
from ..errors import InvalidArgumentError
from .audit import AuditLog
from .console import Console
from .devices import Device, DeviceRegistry
from .errors import Refused
from .ratelimit import RateLimiter
from .sessions import SESSION_COOKIE, SessionSigner

if TYPE_CHECKING:
    from starlette.applications import Starlette
    from starlette.requests import Request
    from starlette.responses import Response

__all__ = ["Limits", "create_app"]

_MAX_BODY = 4096
_PAGES = {"tablet": "/tablet", "observer": "/observe", "operator": "/status"}
_STATIC = {
    "console.css": "text/css; charset=utf-8",
    "console.js": "text/javascript; charset=utf-8",
    "login.js": "text/javascript; charset=utf-8",
    "tablet.js": "text/javascript; charset=utf-8",
    "observe.js": "text/javascript; charset=utf-8",
    "status.js": "text/javascript; charset=utf-8",
}
_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self'; "
        "connect-src 'self'; form-action 'self'; frame-ancestors 'none'; base-uri 'none'"
    ),
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",  # "no-referrer" makes Chromium send Origin: null
    "Cache-Control": "no-store",
}


@attrs.frozen
class Limits:
    """Token-bucket limits as (capacity, refill per second).

    ``request``: every request, per IP; ``post``: every POST, per device;
    ``login``: login attempts and unauthenticated requests, per IP.
    """

    request: tuple[float, float] = (120.0, 20.0)
    post: tuple[float, float] = (10.0, 1.0)
    login: tuple[float, float] = (10.0, 0.2)


def _resource(name: str) -> str:
    return (importlib.resources.files(__package__) / "static" / name).read_text(encoding="utf-8")


@attrs.define
class _Who:
    device: Device | None = None
    cookie: str | None = None


def create_app(
    console: Console,
    registry: DeviceRegistry,
    *,
    audit: AuditLog | None = None,
    limits: Limits | None = None,
    session_ttl: float = 7 * 24 * 3600.0,
    clock: Callable[[], float] = time.monotonic,
) -> Starlette:
    """The console's ASGI app around ``console`` (its learner and lock) and ``registry``.

    Parameters
    ----------
    console : Console
        The learner, lock and encounter feed the app reads and writes.
    registry : DeviceRegistry
        The devices allowed in (see ``speechbandit console add-device``).
    audit : AuditLog, optional
        Where every request is recorded; logging only if None.
    limits : Limits, optional
        The rate limits; :class:`Limits` () by default.
    session_ttl : float
        Seconds a login lasts.
    clock : callable
        The rate limiter's clock (monotonic seconds).
    """
    require("starlette", "console")
    from starlette import applications, concurrency, responses, routing

    if not isinstance(console, Console):
        raise InvalidArgumentError(f"console must be a Console, got {console!r}")
    if not isinstance(registry, DeviceRegistry):
        raise InvalidArgumentError(f"registry must be a DeviceRegistry, got {registry!r}")
    limits = Limits() if limits is None else limits
    log = AuditLog(None) if audit is None else audit
    per_ip = RateLimiter(*limits.request, clock=clock)
    per_device = RateLimiter(*limits.post, clock=clock)
    logins = RateLimiter(*limits.login, clock=clock)
    pages = {name: _resource(name) for name in ("login.html", "tablet.html", "observe.html")}
    pages["status.html"] = _resource("status.html")

    def signer() -> SessionSigner:
        return SessionSigner(registry.secret(), ttl=session_ttl)

    def ip_of(request: Request) -> str:
        return request.client.host if request.client is not None else "unknown"

    def identify(request: Request) -> _Who:
        cookie = request.cookies.get(SESSION_COOKIE)
        verified = signer().verify(cookie)
        if verified is None or cookie is None:
            return _Who()
        device = registry.get(verified[0])
        if device is None or device.epoch != verified[1]:
            return _Who()
        return _Who(device, cookie)

    def same_origin(request: Request) -> bool:
        origin = request.headers.get("origin")
        if origin is not None:
            expected = f"{request.url.scheme}://{request.headers.get('host', '')}"
            return origin == expected
        site = request.headers.get("sec-fetch-site")
        return site is None or site in ("same-origin", "none")

    async def read_form(request: Request) -> dict[str, str]:
        kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if kind != "application/x-www-form-urlencoded":
            raise Refused(415, "send an application/x-www-form-urlencoded form")
        declared = request.headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > _MAX_BODY):
            raise Refused(413, f"a form is at most {_MAX_BODY} bytes")
        body = b""
        async for chunk in request.stream():
            body += chunk
            if len(body) > _MAX_BODY:
                raise Refused(413, f"a form is at most {_MAX_BODY} bytes")
        try:
            pairs = parse_qsl(body.decode("utf-8"), keep_blank_values=True, strict_parsing=False)
        except UnicodeDecodeError as exc:
            raise Refused(400, "a form must be UTF-8") from exc
        form: dict[str, str] = {}
        for key, value in pairs:
            if key in form:
                raise Refused(400, f"the field {key!r} is given twice")
            form[key] = value
        return form

    def finish(
        request: Request, who: _Who, response: Response, reason: str, **extra: Any
    ) -> Response:
        for header, value in _HEADERS.items():
            response.headers.setdefault(header, value)
        device = who.device
        log.record(
            ip=ip_of(request),
            who=None if device is None else device.name,
            role=None if device is None else device.role,
            method=request.method,
            path=request.url.path,
            status=response.status_code,
            reason=reason,
            **getattr(request.state, "audit", {}),
            **extra,
        )
        return response

    def refusal(request: Request, error: Refused) -> Response:
        if request.url.path == "/login":  # a person at a form: the form again, with why
            message = html.escape(f"{error.reason} / ログインできません")
            response: Response = responses.HTMLResponse(
                pages["login.html"].replace("{{error}}", message), status_code=error.status
            )
        elif request.url.path.startswith("/api/") or request.method == "POST":
            response = responses.JSONResponse(
                {"ok": False, "error": error.reason}, status_code=error.status
            )
        else:
            body = (
                '<!doctype html><html lang="en"><head><meta charset="utf-8">'
                '<meta name="viewport" content="width=device-width, initial-scale=1">'
                '<link rel="stylesheet" href="/static/console.css"><title>speechbandit</title>'
                f'</head><body><main class="notice"><h1>{error.status}</h1>'
                f"<p>{html.escape(error.reason)}</p>"
                '<p><a href="/login">Log in / ログイン</a></p></main></body></html>'
            )
            response = responses.HTMLResponse(body, status_code=error.status)
        if error.status == 429:
            response.headers["Retry-After"] = "5"
        return response

    Handler = Callable[["Request", _Who, dict[str, str]], Awaitable[tuple[Any, str]]]

    def endpoint(roles: tuple[str, ...] | None, handler: Handler) -> Any:
        async def run(request: Request) -> Response:
            who = identify(request)  # who the cookie says, for the audit, before any check
            try:
                ip = ip_of(request)
                if not per_ip.allow(ip):
                    raise Refused(429, "too many requests from this address")
                post = request.method == "POST"
                if post and not same_origin(request):
                    raise Refused(403, "cross-site request")
                if roles is not None:
                    if who.device is None:
                        if not logins.allow(ip):
                            raise Refused(429, "too many unauthenticated requests")
                        raise Refused(401, "log in with your device's link first")
                    if who.device.role not in roles:
                        raise Refused(403, f"the {who.device.role} role may not use this page")
                form: dict[str, str] = {}
                if post:
                    key = ("device", who.device.name) if who.device is not None else ("ip", ip)
                    if not per_device.allow(key):
                        raise Refused(429, "too many posts from this device")
                    form = await read_form(request)
                    # Logged-in endpoints need the session's CSRF token; the login form has
                    # none to give (the token it posts is the secret), only its origin.
                    if roles is not None and not signer().check_csrf(
                        str(who.cookie), form.get("csrf")
                    ):
                        raise Refused(403, "missing or wrong CSRF token")
                result, reason = await handler(request, who, form)
            except Refused as error:
                return finish(request, who, refusal(request, error), error.reason)
            response = result if not isinstance(result, dict) else responses.JSONResponse(result)
            return finish(request, who, response, reason)

        return run

    def page(name: str, who: _Who) -> Response:
        assert who.device is not None and who.cookie is not None
        text = (
            pages[name]
            .replace("{{csrf}}", signer().csrf(who.cookie))
            .replace("{{name}}", html.escape(who.device.name))
        )
        return responses.HTMLResponse(text)

    async def login_page(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        return responses.HTMLResponse(pages["login.html"].replace("{{error}}", "")), "login page"

    async def login(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        if not logins.allow(ip_of(request)):
            raise Refused(429, "too many login attempts")
        device = registry.authenticate(form.get("token"))
        if device is None:
            raise Refused(401, "unknown token")
        cookie = signer().issue(device.name, device.epoch)
        response = responses.RedirectResponse(_PAGES[device.role], status_code=303)
        response.set_cookie(
            SESSION_COOKIE,
            cookie,
            max_age=int(session_ttl),
            path="/",
            httponly=True,
            samesite="strict",
            secure=request.url.scheme == "https",
        )
        who.device = device
        return response, "logged in"

    async def logout(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        response = responses.RedirectResponse("/login", status_code=303)
        response.delete_cookie(SESSION_COOKIE, path="/")
        return response, "logged out"

    async def home(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        current = identify(request)
        target = "/login" if current.device is None else _PAGES[current.device.role]
        return responses.RedirectResponse(target, status_code=303), f"redirect to {target}"

    def page_handler(name: str) -> Handler:
        async def show(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
            return page(name, who), f"{name} page"

        return show

    async def encounter(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        assert who.device is not None
        device = who.device
        state = await concurrency.run_in_threadpool(console.encounter, device.role, device.name)
        return state, "encounter polled"

    async def rate(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        assert who.device is not None
        request.state.audit = {"decision": form.get("decision"), "rating": form.get("rating")}
        result = await concurrency.run_in_threadpool(
            console.rate, who.device.name, form.get("decision"), form.get("rating")
        )
        return {"ok": True, **result}, f"rated {result['decision']}: {result['rating']}"

    async def vote(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        assert who.device is not None
        request.state.audit = {"decision": form.get("decision"), "vote": form.get("vote")}
        choice = {"success": True, "failure": False}.get(form.get("vote", ""))
        if choice is None:
            raise Refused(400, "a vote is success or failure")
        result = await concurrency.run_in_threadpool(
            console.vote, who.device.name, form.get("decision"), choice
        )
        sent = " (majority sent to the learner)" if result["sent"] else ""
        return {"ok": True, **result}, (
            f"voted {form['vote']} on {result['decision']}, {result['votes']} of "
            f"{result['voters']}{sent}"
        )

    async def status(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        return await concurrency.run_in_threadpool(console.status), "status polled"

    def static_handler(name: str) -> Handler:
        async def serve(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
            return responses.Response(_resource(name), media_type=_STATIC[name]), "static"

        return serve

    async def not_found(request: Request, exc: Exception) -> Response:
        code = getattr(exc, "status_code", 404)
        error = Refused(code, "no such page" if code == 404 else "method not allowed")
        return finish(request, _Who(), refusal(request, error), error.reason)

    async def server_error(request: Request, exc: Exception) -> Response:
        error = Refused(500, f"internal error: {type(exc).__name__}")
        return finish(request, _Who(), refusal(request, error), error.reason)

    route = routing.Route
    routes = [
        route("/", endpoint(None, home), methods=["GET"]),
        route("/login", endpoint(None, login_page), methods=["GET"]),
        route("/login", endpoint(None, login), methods=["POST"]),
        route("/logout", endpoint(("tablet", "observer", "operator"), logout), methods=["POST"]),
        route("/tablet", endpoint(("tablet",), page_handler("tablet.html")), methods=["GET"]),
        route("/observe", endpoint(("observer",), page_handler("observe.html")), methods=["GET"]),
        route("/status", endpoint(("operator",), page_handler("status.html")), methods=["GET"]),
        route("/api/encounter", endpoint(("tablet", "observer"), encounter), methods=["GET"]),
        route("/api/rate", endpoint(("tablet",), rate), methods=["POST"]),
        route("/api/vote", endpoint(("observer",), vote), methods=["POST"]),
        route("/api/status", endpoint(("operator",), status), methods=["GET"]),
    ] + [
        route(f"/static/{name}", endpoint(None, static_handler(name)), methods=["GET"])
        for name in _STATIC
    ]
    app: Starlette = applications.Starlette(
        routes=routes, exception_handlers={404: not_found, 405: not_found, 500: server_error}
    )
    app.state.console = console
    app.state.registry = registry
    return app
