"""The console as an ASGI app (Starlette): pages, login, and the JSON endpoints.

Routes
------
``GET /login``, ``POST /login`` (form ``token``), ``POST /logout``;
``GET /tablet`` (role tablet), ``/observe`` (observer), ``/status`` (operator);
``GET /api/encounter`` (tablet, observer), ``POST /api/rate`` (tablet: ``decision``,
``rating``, ``csrf``), ``POST /api/vote`` (observer: ``decision``, ``vote`` =
success|failure, ``csrf``), ``GET /api/status`` (operator), ``GET`` and ``POST
/api/context`` (operator: the next visitor's ``crowd`` and ``group``, ``csrf``);
``/static/...``. The tablet has no ``/logout`` (the operator removes devices).

Every request is rate limited per IP address, every POST also per device,
and failed logins per device name and per IP; every one is audited. A POST must come from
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
from ..checks import number
from ..errors import InvalidArgumentError
from .audit import AuditLog
from .console import Console
from .context import OperatorContext
from .devices import Device, DeviceRegistry
from .errors import Refused
from .ratelimit import RateLimiter
from .sessions import SESSION_COOKIE, SessionSigner, SessionTable, sessions_path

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


Handler = Callable[["Request", _Who, dict[str, str]], Awaitable[tuple[Any, str]]]


def create_app(
    console: Console,
    registry: DeviceRegistry,
    *,
    audit: AuditLog | None = None,
    limits: Limits | None = None,
    session_ttl: float = 7 * 24 * 3600.0,
    clock: Callable[[], float] = time.monotonic,
    context: OperatorContext | None = None,
    fleet: tuple[str, str] | None = None,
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
    context : OperatorContext, optional
        What the operator page sets for the next visitor (crowd, group); the
        robot reads it as its ``ContextSource``. A new one if None.
    fleet : (str, str), optional
        The Redis URL and name of the robot's fleet: ``/api/status`` (and the
        status page) then show its robots, their lag and the fleet's
        posteriors (:func:`speechbandit.fleet.fleet_status`).
    """
    require("starlette", "console")
    from starlette import applications

    if not isinstance(console, Console):
        raise InvalidArgumentError(f"console must be a Console, got {console!r}")
    if not isinstance(registry, DeviceRegistry):
        raise InvalidArgumentError(f"registry must be a DeviceRegistry, got {registry!r}")
    if context is not None and not isinstance(context, OperatorContext):
        raise InvalidArgumentError(f"context must be an OperatorContext, got {context!r}")
    number(low=0, low_open=True)("session_ttl", session_ttl)
    if fleet is not None and (
        not isinstance(fleet, tuple)
        or len(fleet) != 2
        or not all(isinstance(part, str) and part for part in fleet)
    ):
        raise InvalidArgumentError(f"fleet must be (url, fleet_name), got {fleet!r}")
    site = _Site(
        console,
        registry,
        log=AuditLog(None) if audit is None else audit,
        limits=Limits() if limits is None else limits,
        session_ttl=session_ttl,
        clock=clock,
        context=OperatorContext() if context is None else context,
    )
    site.fleet = fleet
    from starlette.middleware import Middleware

    app: Starlette = applications.Starlette(
        routes=site.routes(),
        exception_handlers={404: site.not_found, 405: site.not_found, 500: site.server_error},
        middleware=[Middleware(_AuditEvery, site=site)],
    )
    app.state.console = console
    app.state.registry = registry
    app.state.context = site.context
    return app


class _AuditEvery:
    """ASGI middleware: every response is audited, the router's own too (a 307 to add or drop
    a trailing slash), and carries the console's security headers."""

    def __init__(self, app: Any, site: _Site) -> None:
        self.app = app
        self.site = site

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started: list[Any] = []

        async def sending(message: Any) -> None:
            if message["type"] == "http.response.start":
                present = {bytes(k).lower() for k, _ in message.get("headers", [])}
                extra = [
                    (k.lower().encode(), v.encode())
                    for k, v in _HEADERS.items()
                    if k.lower().encode() not in present
                ]
                message = {**message, "headers": [*message.get("headers", []), *extra]}
                started.append(message)
            await send(message)

        await self.app(scope, receive, sending)
        if not started or scope.get("state", {}).get("audited"):
            return
        from starlette.requests import Request

        request = Request(scope)
        status = int(started[0]["status"])
        headers = {bytes(k).lower(): bytes(v) for k, v in started[0].get("headers", [])}
        location = headers.get(b"location", b"").decode("latin-1")
        reason = f"redirect to {location}" if 300 <= status < 400 else "answered by the router"
        self.site.audit(request, self.site.identify(request), status, reason)


class _Site:
    """The app's parts, in named steps: who is asking, the checks every request passes
    (:meth:`endpoint`), the pages and JSON endpoints, and the response with its audit."""

    def __init__(
        self,
        console: Console,
        registry: DeviceRegistry,
        *,
        log: AuditLog,
        limits: Limits,
        session_ttl: float,
        clock: Callable[[], float],
        context: OperatorContext,
    ) -> None:
        self.console = console
        self.registry = registry
        self.log = log
        self.session_ttl = session_ttl
        self.context = context
        self.fleet: tuple[str, str] | None = None
        self.per_ip = RateLimiter(*limits.request, clock=clock)
        self.per_device = RateLimiter(*limits.post, clock=clock)
        self.logins = RateLimiter(*limits.login, clock=clock)
        # Server-side sessions: a signed cookie counts only while its nonce is live here.
        self.sessions = SessionTable(sessions_path(registry.path))
        names = ("login.html", "tablet.html", "observe.html", "status.html")
        self.pages = {name: _resource(name) for name in names}

    # -- who is asking -------------------------------------------------------

    def signer(self) -> SessionSigner:
        return SessionSigner(self.registry.secret(), ttl=self.session_ttl)

    @staticmethod
    def ip_of(request: Request) -> str:
        # The peer's address; a proxy's X-Forwarded-For only when the server trusts it.
        return request.client.host if request.client is not None else "unknown"

    def identify(self, request: Request) -> _Who:
        cookie = request.cookies.get(SESSION_COOKIE)
        verified = self.signer().verify(cookie)
        if verified is None or cookie is None:
            return _Who()
        device = self.registry.get(verified[0])
        if device is None or device.epoch != verified[1]:
            return _Who()
        if not self.sessions.live(SessionSigner.session_id(cookie), device.name):
            return _Who()  # logged out (or never issued here): a copied cookie is dead
        return _Who(device, cookie)

    @staticmethod
    def same_origin(request: Request) -> bool:
        origin = request.headers.get("origin")
        if origin is not None:
            expected = f"{request.url.scheme}://{request.headers.get('host', '')}"
            return origin == expected
        site = request.headers.get("sec-fetch-site")
        return site is None or site in ("same-origin", "none")

    # -- the checks every request passes -------------------------------------

    def endpoint(self, roles: tuple[str, ...] | None, handler: Handler) -> Any:
        """``handler`` behind the rate limits, origin, role and CSRF checks, audited."""

        async def run(request: Request) -> Response:
            from starlette import responses

            who = self.identify(request)  # who the cookie says, for the audit, before any check
            try:
                form = await self.admit(request, who, roles)
                result, reason = await handler(request, who, form)
            except Refused as error:
                return self.finish(request, who, self.refusal(request, error), error.reason)
            response = result if not isinstance(result, dict) else responses.JSONResponse(result)
            return self.finish(request, who, response, reason)

        return run

    async def admit(
        self, request: Request, who: _Who, roles: tuple[str, ...] | None
    ) -> dict[str, str]:
        """Check a request before its handler runs; its form if it is a POST."""
        ip = self.ip_of(request)
        if not self.per_ip.allow(ip):
            raise Refused(429, "too many requests from this address")
        post = request.method == "POST"
        if post and not self.same_origin(request):
            raise Refused(403, "cross-site request")
        if roles is not None:
            if who.device is None:
                if not self.logins.allow(("ip", ip)):
                    raise Refused(429, "too many unauthenticated requests")
                raise Refused(401, "log in with your device's link first")
            if who.device.role not in roles:
                raise Refused(403, f"the {who.device.role} role may not use this page")
        if not post:
            return {}
        key = ("device", who.device.name) if who.device is not None else ("ip", ip)
        if not self.per_device.allow(key):
            raise Refused(429, "too many posts from this device")
        form = await self.read_form(request)
        # Logged-in endpoints need the session's CSRF token; the login form has
        # none to give (the token it posts is the secret), only its origin.
        if roles is not None and not self.signer().check_csrf(str(who.cookie), form.get("csrf")):
            raise Refused(403, "missing or wrong CSRF token")
        return form

    @staticmethod
    async def read_form(request: Request) -> dict[str, str]:
        """The URL-encoded form of at most 4 KiB, each field once."""
        from starlette.requests import ClientDisconnect

        kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if kind != "application/x-www-form-urlencoded":
            raise Refused(415, "send an application/x-www-form-urlencoded form")
        declared = request.headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > _MAX_BODY):
            raise Refused(413, f"a form is at most {_MAX_BODY} bytes")
        body = b""
        try:
            async for chunk in request.stream():
                body += chunk
                if len(body) > _MAX_BODY:
                    raise Refused(413, f"a form is at most {_MAX_BODY} bytes")
        except ClientDisconnect:
            # The client went away mid-body: its mistake (or its network's), not ours.
            raise Refused(400, "the request body was cut short (the client disconnected)") from None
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

    # -- the response and its audit record ------------------------------------

    def finish(
        self, request: Request, who: _Who, response: Response, reason: str, **extra: Any
    ) -> Response:
        for header, value in _HEADERS.items():
            response.headers.setdefault(header, value)
        self.audit(request, who, response.status_code, reason, **extra)
        return response

    def audit(self, request: Request, who: _Who, status: int, reason: str, **extra: Any) -> None:
        """One audit record for ``request``'s response (marked, so it is recorded once)."""
        request.state.audited = True
        device = who.device
        self.log.record(
            ip=self.ip_of(request),
            who=None if device is None else device.name,
            role=None if device is None else device.role,
            method=request.method,
            path=request.url.path,
            status=status,
            reason=reason,
            **getattr(request.state, "audit", {}),
            **extra,
        )

    def refusal(self, request: Request, error: Refused) -> Response:
        from starlette import responses

        response: Response
        if request.url.path == "/login":  # a person at a form: the form again, with why
            message = html.escape(f"{error.reason} / ログインできません")
            response = responses.HTMLResponse(
                self.pages["login.html"].replace("{{error}}", message), status_code=error.status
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

    async def not_found(self, request: Request, exc: Exception) -> Response:
        code = getattr(exc, "status_code", 404)
        error = Refused(code, "no such page" if code == 404 else "method not allowed")
        return self.finish(request, _Who(), self.refusal(request, error), error.reason)

    async def server_error(self, request: Request, exc: Exception) -> Response:
        error = Refused(500, f"internal error: {type(exc).__name__}")
        try:  # the device that caused it, as the cookie says
            who = self.identify(request)
        except Exception:  # the device file itself may be what failed
            who = _Who()
        return self.finish(request, who, self.refusal(request, error), error.reason)

    # -- logging in and out ----------------------------------------------------

    async def login_page(
        self, request: Request, who: _Who, form: dict[str, str]
    ) -> tuple[Any, str]:
        from starlette import responses

        page = self.pages["login.html"].replace("{{error}}", "")
        return responses.HTMLResponse(page), "login page"

    async def login(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        """Exchange a device's token for a session cookie.

        Failed logins are limited per device name (when the form names a device
        that exists) and per address otherwise: bad tokens tried for one device, or
        by clients sharing one address, lock out neither the other devices nor a
        device that names itself. Every failure also counts against its address.
        """
        from starlette import responses

        ip = self.ip_of(request)
        named = form.get("device") or None
        known = named is not None and self.registry.get(named) is not None
        bucket = ("device", named) if known else ("ip", ip)
        if not self.logins.has(bucket):
            raise Refused(429, "too many failed logins")
        device = self.registry.authenticate(form.get("token"))
        if device is None or (named is not None and device.name != named):
            self.logins.allow(bucket)
            if known:
                self.logins.allow(("ip", ip))
            request.state.audit = {"device": named}
            raise Refused(401, "unknown token")
        cookie = self.signer().issue(device.name, device.epoch)
        self.sessions.add(SessionSigner.session_id(cookie), device.name, ttl=self.session_ttl)
        response = responses.RedirectResponse(_PAGES[device.role], status_code=303)
        response.set_cookie(
            SESSION_COOKIE,
            cookie,
            max_age=int(self.session_ttl),
            path="/",
            httponly=True,
            samesite="strict",
            secure=request.url.scheme == "https",
        )
        who.device = device
        return response, "logged in"

    async def logout(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import responses

        if who.cookie is not None:  # the session ends on the server, not only in this browser
            self.sessions.revoke(SessionSigner.session_id(who.cookie))
        response = responses.RedirectResponse("/login", status_code=303)
        response.delete_cookie(SESSION_COOKIE, path="/")
        return response, "logged out"

    async def home(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import responses

        current = self.identify(request)
        target = "/login" if current.device is None else _PAGES[current.device.role]
        return responses.RedirectResponse(target, status_code=303), f"redirect to {target}"

    # -- pages and JSON endpoints ----------------------------------------------

    def page(self, name: str) -> Handler:
        async def show(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
            from starlette import responses

            assert who.device is not None and who.cookie is not None
            text = (
                self.pages[name]
                .replace("{{csrf}}", self.signer().csrf(who.cookie))
                .replace("{{name}}", html.escape(who.device.name))
            )
            return responses.HTMLResponse(text), f"{name} page"

        return show

    async def encounter(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import concurrency

        assert who.device is not None
        device = who.device
        state = await concurrency.run_in_threadpool(
            self.console.encounter, device.role, device.name
        )
        return state, "encounter polled"

    async def rate(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import concurrency

        assert who.device is not None
        request.state.audit = {"decision": form.get("decision"), "rating": form.get("rating")}
        result = await concurrency.run_in_threadpool(
            self.console.rate, form.get("decision"), form.get("rating"), who=who.device.name
        )
        return {"ok": True, **result}, f"rated {result['decision']}: {result['rating']}"

    async def vote(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import concurrency

        assert who.device is not None
        request.state.audit = {"decision": form.get("decision"), "vote": form.get("vote")}
        choice = {"success": True, "failure": False}.get(form.get("vote", ""))
        if choice is None:
            raise Refused(400, "a vote is success or failure")
        result = await concurrency.run_in_threadpool(
            self.console.vote, who.device.name, form.get("decision"), choice
        )
        sent = " (majority sent to the learner)" if result["sent"] else ""
        return {"ok": True, **result}, (
            f"voted {form['vote']} on {result['decision']}, {result['votes']} of "
            f"{result['voters']}{sent}"
        )

    async def status(self, request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
        from starlette import concurrency

        next_visitor = dict(self.context.context())
        status = await concurrency.run_in_threadpool(self.console.status, next_visitor or None)
        if self.fleet is not None:
            status["fleet"] = await concurrency.run_in_threadpool(self.fleet_state)
        return status, "status polled"

    def fleet_state(self) -> dict[str, Any]:
        """The fleet's robots, lag and posteriors, or why they cannot be read now."""
        assert self.fleet is not None
        from ..errors import SpeechBanditError
        from ..fleet import fleet_status

        url, name = self.fleet
        try:
            found = fleet_status(url, name)
        except SpeechBanditError as exc:  # Redis down, a key it cannot read: the page says so
            return {"fleet": name, "error": str(exc)}
        found["posteriors"] = {
            arm: {"alpha": float(a), "beta": float(b), "mean": float(a) / (float(a) + float(b))}
            for arm, (a, b) in found["posteriors"].items()
        }
        return found

    def context_state(self) -> dict[str, Any]:
        return {
            "context": dict(self.context.context()),
            "variables": {k: list(v) for k, v in self.context.variables.items()},
        }

    async def get_context(
        self, request: Request, who: _Who, form: dict[str, str]
    ) -> tuple[Any, str]:
        return self.context_state(), "context polled"

    async def set_context(
        self, request: Request, who: _Who, form: dict[str, str]
    ) -> tuple[Any, str]:
        """Set the next visitor's context: a field per variable, its level or '' (unknown)."""
        given = {k: v for k, v in form.items() if k != "csrf"}
        request.state.audit = {"context": given}
        unknown = sorted(set(given) - set(self.context.variables))
        if unknown or not given:
            raise Refused(400, f"set one or more of {', '.join(self.context.variables)}")
        try:
            now = self.context.set(**{k: (v or None) for k, v in given.items()})
        except InvalidArgumentError as exc:
            raise Refused(400, str(exc)) from exc
        shown = ", ".join(f"{k}={v}" for k, v in now.items()) or "nothing"
        return {"ok": True, **self.context_state()}, f"context set: {shown}"

    def static(self, name: str) -> Handler:
        async def serve(request: Request, who: _Who, form: dict[str, str]) -> tuple[Any, str]:
            from starlette import responses

            return responses.Response(_resource(name), media_type=_STATIC[name]), "static"

        return serve

    # -- the routes ------------------------------------------------------------

    def routes(self) -> list[Any]:
        from starlette.routing import Route

        endpoint = self.endpoint
        # A tablet has no log-out: a visitor could tap it, and the kiosk would be lost
        # until its token is re-issued. The operator removes devices instead.
        return [
            Route("/", endpoint(None, self.home), methods=["GET"]),
            Route("/login", endpoint(None, self.login_page), methods=["GET"]),
            Route("/login", endpoint(None, self.login), methods=["POST"]),
            Route("/logout", endpoint(("observer", "operator"), self.logout), methods=["POST"]),
            Route("/tablet", endpoint(("tablet",), self.page("tablet.html")), methods=["GET"]),
            Route("/observe", endpoint(("observer",), self.page("observe.html")), methods=["GET"]),
            Route("/status", endpoint(("operator",), self.page("status.html")), methods=["GET"]),
            Route("/api/encounter", endpoint(("tablet", "observer"), self.encounter)),
            Route("/api/rate", endpoint(("tablet",), self.rate), methods=["POST"]),
            Route("/api/vote", endpoint(("observer",), self.vote), methods=["POST"]),
            Route("/api/status", endpoint(("operator",), self.status), methods=["GET"]),
            Route("/api/context", endpoint(("operator",), self.get_context), methods=["GET"]),
            Route("/api/context", endpoint(("operator",), self.set_context), methods=["POST"]),
        ] + [
            Route(f"/static/{name}", endpoint(None, self.static(name)), methods=["GET"])
            for name in _STATIC
        ]
