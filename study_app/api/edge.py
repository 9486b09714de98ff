"""What every request meets before any route: Host allowlist, body limits, JSON sanity, headers.

One pure ASGI middleware (``EdgeMiddleware``), outermost in the stack, so that nothing behind it
sees a request it would have to defend against:

* **Host allowlist**: the host of ``STUDY_APP_PUBLIC_BASE_URL``, ``STUDY_APP_ALLOWED_HOSTS`` and
  loopback names; any other ``Host`` (Starlette's ``testserver`` too, unless a test allows
  it) gets 400 (a WebSocket is closed with 1008). Links and QR codes are built from the
  request only after this check.
* **Body size**: a body over ``STUDY_APP_MAX_BODY_BYTES`` (1 MB) is refused with 413 before it is
  read into memory (by ``Content-Length``) or as soon as it grows past the limit (chunked).
* **One header of each kind that decides how a request is read**: two ``Host``,
  ``Content-Type``, ``Content-Length`` or ``Transfer-Encoding`` headers -> 400 (the checks here
  and the app behind would otherwise read different ones).
* **One body parser, whatever the Content-Type says**: a form (``x-www-form-urlencoded``) is
  decoded and refused (422) with a NUL or a lone surrogate in a name or value, not UTF-8 ->
  400; ``multipart/form-data`` with a NUL byte -> 422. Every other body - JSON, ``text/plain``,
  no Content-Type, anything - is parsed as JSON once, here: not JSON or not UTF-8 -> 400;
  nested deeper than ``MAX_JSON_DEPTH``, a number longer than ``MAX_NUMBER_CHARS``,
  ``NaN``/``Infinity``, a lone UTF-16 surrogate or a NUL character in any string or key -> 422,
  each with a message naming the problem. The parsed value goes to the routes
  (`parsed_json`), so no route parses a body the edge has not checked. Both databases then
  store exactly what the routes validated.
* **NUL in the URL**: a ``%00`` in the path or query -> 400 (PostgreSQL cannot store it).
* **Security headers** on every response: a Content-Security-Policy without inline scripts,
  ``X-Frame-Options: DENY`` and ``frame-ancestors 'none'``, ``X-Content-Type-Options: nosniff``,
  ``Referrer-Policy: no-referrer`` (questionnaire links carry their token in the path),
  ``Cross-Origin-Opener-Policy`` and a ``Permissions-Policy`` that turns off what no page uses.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

MAX_JSON_DEPTH = 32  # the deepest body of the API is 3 levels
MAX_NUMBER_CHARS = 40  # longer than any int64 or double written out
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1", "[::1]")
# Headers whose second copy would let this middleware and the app read different requests.
SINGLE_HEADERS = (b"host", b"content-type", b"content-length", b"transfer-encoding")
# Where the edge leaves the parsed JSON body for the routes (``scope["state"]``).
PARSED_JSON_KEY = "edge_json_body"
NO_BODY = object()

_BAD_CHARACTER = re.compile("[\x00\ud800-\udfff]")

CSP_STRICT = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; font-src 'self'; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'none'"
)
# The dashboard is as strict as the participant pages: its templates carry no style="..."
# and the report's figures come as images (tests/dashboard/test_browser.py watches for
# violations in Chromium).
CSP_DASHBOARD = CSP_STRICT
# FastAPI's /docs and /redoc load Swagger UI / ReDoc from their CDN with an inline bootstrap.
_DOCS_CDN = "https://cdn.jsdelivr.net"
CSP_API_DOCS = (
    f"default-src 'self'; script-src 'self' 'unsafe-inline' {_DOCS_CDN}; "
    f"style-src 'self' 'unsafe-inline' {_DOCS_CDN}; img-src 'self' data: https:; "
    f"worker-src 'self' blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'"
)
DOCS_PATHS = ("/docs", "/redoc")
STRICT_PATH_PREFIXES = ("/q/", "/static/participant/")

COMMON_HEADERS: tuple[tuple[bytes, bytes], ...] = (
    (b"x-frame-options", b"DENY"),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=(), payment=(), usb=()"),
)


class BodyRefusedError(ValueError):
    """A request body refused at the edge: ``status`` and a message naming the problem."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def allowed_hosts(*, public_base_url: str | None, extra: Iterable[str] = ()) -> frozenset[str]:
    """Host names (without port, lower case) the app answers to."""
    names = {*LOOPBACK_HOSTS, *(h.strip().lower() for h in extra if h.strip())}
    if public_base_url:
        host = urlsplit(public_base_url).hostname
        if host:
            names.add(host.lower())
    return frozenset(names)


def host_name(header: str) -> str:
    """The host of a ``Host`` header without its port (IPv6 literals keep their brackets)."""
    value = header.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        return value[: end + 1] if end > 0 else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def json_depth_exceeds(raw: bytes, limit: int) -> bool:
    """True when ``raw`` nests arrays/objects deeper than ``limit`` (strings' brackets aside)."""
    if raw.count(b"[") + raw.count(b"{") <= limit:
        return False  # cannot nest deeper than the brackets it has: skip the scan
    depth = 0
    in_string = False
    escaped = False
    for byte in raw:
        if in_string:
            if escaped:
                escaped = False
            elif byte == 0x5C:  # backslash
                escaped = True
            elif byte == 0x22:  # quote
                in_string = False
        elif byte == 0x22:
            in_string = True
        elif byte in (0x5B, 0x7B):
            depth += 1
            if depth > limit:
                return True
        elif byte in (0x5D, 0x7D):
            depth -= 1
    return False


def _number(kind: str) -> Any:
    def parse(text: str) -> int | float:
        if len(text) > MAX_NUMBER_CHARS:
            raise BodyRefusedError(
                422,
                f"a number in the body has {len(text)} characters; at most "
                f"{MAX_NUMBER_CHARS} are accepted",
            )
        return int(text) if kind == "int" else float(text)

    return parse


def _refuse_constant(name: str) -> Any:
    raise BodyRefusedError(422, f"{name} is not a number this API accepts")


def _check_strings(value: Any, where: str = "body") -> None:
    if isinstance(value, str):
        found = _BAD_CHARACTER.search(value)
        if found:
            what = "a NUL character" if found.group() == "\x00" else "a lone UTF-16 surrogate"
            raise BodyRefusedError(422, f"{where} contains {what} (\\u{ord(found.group()):04x})")
    elif isinstance(value, dict):
        for key, item in value.items():
            _check_strings(key, f"{where}: a key")
            _check_strings(item, f"{where}.{key}" if not _BAD_CHARACTER.search(key) else where)
    elif isinstance(value, list):
        for index, item in enumerate(value):
            _check_strings(item, f"{where}[{index}]")


def parse_json_body(raw: bytes) -> Any:
    """The JSON value of ``raw`` (`NO_BODY` for an empty body); ``BodyRefusedError`` when it is
    not JSON every route and database can take."""
    if not raw.strip():
        return NO_BODY  # routes say themselves whether they need a body
    if json_depth_exceeds(raw, MAX_JSON_DEPTH):
        raise BodyRefusedError(422, f"the JSON body is nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise BodyRefusedError(
            400, f"the request body is not JSON: it is not UTF-8 ({error.reason})"
        ) from error
    try:
        data = json.loads(
            text,
            parse_int=_number("int"),
            parse_float=_number("float"),
            parse_constant=_refuse_constant,
        )
    except json.JSONDecodeError as error:
        raise BodyRefusedError(400, f"the request body is not JSON: {error}") from error
    except RecursionError as error:  # unreachable after the depth check; kept as a guard
        raise BodyRefusedError(422, "the JSON body is nested too deeply") from error
    _check_strings(data)
    return data


def check_json_body(raw: bytes) -> None:
    """Raise ``BodyRefusedError`` when ``raw`` is not JSON every route and database can take."""
    parse_json_body(raw)


def check_form_body(raw: bytes) -> None:
    """Refuse an url-encoded form with a NUL or lone surrogate in it, or not UTF-8."""
    try:
        text = raw.decode("utf-8")
        fields = parse_qsl(text, keep_blank_values=True, encoding="utf-8", errors="strict")
    except UnicodeDecodeError as error:
        raise BodyRefusedError(400, f"the form is not UTF-8 ({error.reason})") from error
    for name, value in fields:
        _check_strings(name, "the form: a field name")
        _check_strings(value, f"the form field {name!r}" if "\x00" not in name else "the form")


def check_body(content_type: str, raw: bytes) -> Any:
    """The one parser of every request body (see the module docstring): the parsed JSON value,
    or `NO_BODY` for an empty body or a form."""
    kind = content_type.split(";", 1)[0].strip().lower()
    if kind == "application/x-www-form-urlencoded":
        check_form_body(raw)
        return NO_BODY
    if kind == "multipart/form-data":
        if b"\x00" in raw:
            raise BodyRefusedError(422, "the form contains a NUL byte")
        return NO_BODY
    return parse_json_body(raw)


def parsed_json(scope_state: Any) -> Any:
    """The body the edge parsed for this request (`NO_BODY` when it had none)."""
    if isinstance(scope_state, dict):
        return scope_state.get(PARSED_JSON_KEY, NO_BODY)
    return getattr(scope_state, PARSED_JSON_KEY, NO_BODY)


def _repeated(raw_headers: Iterable[tuple[bytes, bytes]]) -> str | None:
    seen: set[bytes] = set()
    for name, _value in raw_headers:
        lower = name.lower()
        if lower in SINGLE_HEADERS and lower in seen:
            return lower.decode().title()
        seen.add(lower)
    return None


def _problem_response(status: int, message: str) -> tuple[Message, Message]:
    body = json.dumps({"detail": message}).encode()
    start: Message = {
        "type": "http.response.start",
        "status": status,
        "headers": [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
        ],
    }
    return start, {"type": "http.response.body", "body": body}


def _csp_for(path: str) -> bytes:
    if path.startswith(STRICT_PATH_PREFIXES):
        return CSP_STRICT.encode()
    if path in DOCS_PATHS or path.startswith("/docs/"):
        return CSP_API_DOCS.encode()
    return CSP_DASHBOARD.encode()


class EdgeMiddleware:
    """The checks and headers of the module docstring, for every HTTP request and WebSocket."""

    def __init__(
        self, app: ASGIApp, *, hosts: frozenset[str], max_body_bytes: int = 1_000_000
    ) -> None:
        self.app = app
        self.hosts = hosts
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        raw_headers = scope.get("headers", [])
        headers = {k.lower(): v for k, v in raw_headers}
        if len(headers) != len(raw_headers):
            twice = _repeated(raw_headers)
            if twice:
                message = f"the request has two {twice} headers; send one"
                if scope["type"] == "websocket":
                    await send({"type": "websocket.close", "code": 1008, "reason": message})
                    return
                await self._send_problem(scope, send, 400, message)
                return
        host = host_name(headers.get(b"host", b"").decode("latin-1"))
        if host not in self.hosts:
            message = (
                f"this server does not answer to the host name {host!r}; set "
                "STUDY_APP_PUBLIC_BASE_URL (or STUDY_APP_ALLOWED_HOSTS) to the name clients use"
            )
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008, "reason": "host not allowed"})
                return
            await self._send_problem(scope, send, 400, message)
            return
        if scope["type"] == "websocket":
            await self.app(scope, receive, send)
            return
        raw_path: bytes = scope.get("raw_path") or scope["path"].encode()
        if (
            b"%00" in raw_path
            or b"%00" in scope.get("query_string", b"")
            or "\x00" in scope["path"]
        ):
            await self._send_problem(scope, send, 400, "the URL contains a NUL character (%00)")
            return
        try:
            receive = await self._checked_body(scope, headers, receive)
        except BodyRefusedError as problem:
            await self._send_problem(scope, send, problem.status, str(problem))
            return
        await self.app(scope, receive, self._with_headers(scope, send))

    async def _checked_body(
        self, scope: Scope, headers: dict[bytes, bytes], receive: Receive
    ) -> Receive:
        """Read the whole body (at most the limit), check it, and replay it to the app."""
        length = headers.get(b"content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError as error:
                raise BodyRefusedError(400, "the Content-Length header is not a number") from error
            if declared > self.max_body_bytes:
                raise BodyRefusedError(413, self._too_large())
        if scope["method"] in ("GET", "HEAD", "OPTIONS") and length is None:
            return receive
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return receive
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                raise BodyRefusedError(413, self._too_large())
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        content_type = headers.get(b"content-type", b"").decode("latin-1")
        parsed = check_body(content_type, body)
        if parsed is not NO_BODY:
            scope.setdefault("state", {})[PARSED_JSON_KEY] = parsed
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return replay

    def _too_large(self) -> str:
        return (
            f"the request body is larger than {self.max_body_bytes} bytes "
            "(STUDY_APP_MAX_BODY_BYTES)"
        )

    def _with_headers(self, scope: Scope, send: Send) -> Send:
        csp = _csp_for(scope["path"])

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in COMMON_HEADERS if k not in present]
                if b"content-security-policy" not in present:
                    extra.append((b"content-security-policy", csp))
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        return send_with_headers

    async def _send_problem(self, scope: Scope, send: Send, status: int, message: str) -> None:
        start, body = _problem_response(status, message)
        wrapped = self._with_headers(scope, send)
        await wrapped(start)
        await wrapped(body)
