"""The studio's one door: only its own page, opened with its own secret, may talk to it.

The studio is a local app, but a browser runs pages from anywhere beside it, and any of them may
open a websocket to 127.0.0.1.  So every request to the studio's port is checked before viser
sees it (as Jupyter checks its token):

* a per-launch secret token (``secrets.token_urlsafe``), in the URL the command prints
  (``/?token=...``); the first page load with it sets an HttpOnly, SameSite=Strict cookie, so the
  page's own assets and its websocket carry it without it showing in later requests;
* every websocket handshake must come from the studio's own origin (``http://host:port``): a page
  of another site has another Origin and gets 403, whatever it knows;
* a request with neither the token nor its cookie gets 403.

viser 1.1 serves its page and its websocket from one ``websockets`` server whose
``process_request`` hook it sets itself; :func:`install` wraps that hook (the only extension
point it has) for the servers whose port has a :class:`Door`, and leaves any other server alone.
"""

from __future__ import annotations

import hmac
import http
import secrets
import threading
from dataclasses import dataclass, field
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

COOKIE = "orthosis_studio_token"
_DOORS: dict[int, "Door"] = {}
_PENDING: list["Door"] = []          # a studio whose server is starting (its port not known yet)
_LOCK = threading.Lock()
_INSTALLED = False


@dataclass
class Door:
    """The policy of one studio: its origin(s) and its secret token."""

    host: str
    port: int = 0
    token: str = field(default_factory=lambda: secrets.token_urlsafe(24))
    refused: int = 0

    @property
    def cookie(self) -> str:
        """The cookie's name: one per port, as cookies are shared by every port of a host."""
        return f"{COOKIE}_{self.port}"

    def origins(self) -> set[str]:
        hosts = {self.host} | ({"127.0.0.1", "localhost"} if self.host in ("127.0.0.1", "localhost") else set())
        return {f"http://{h}:{self.port}" for h in hosts}

    def _has_token(self, request) -> tuple[bool, bool]:
        """(the request carries the token, it came in the query string)."""
        query = parse_qs(urlsplit(request.path).query).get("token", [])
        if any(hmac.compare_digest(q, self.token) for q in query):
            return True, True
        jar = SimpleCookie()
        for header in request.headers.get_all("Cookie"):
            try:
                jar.load(header)
            except Exception:  # noqa: BLE001 - a malformed cookie header is just no token
                continue
        morsel = jar.get(self.cookie)
        return (morsel is not None and hmac.compare_digest(morsel.value, self.token)), False

    def check(self, request) -> str | None:
        """None when the request may pass, else why not (for the 403 body and the log)."""
        is_ws = request.headers.get("Upgrade", "").lower() == "websocket"
        origin = request.headers.get("Origin")
        if is_ws and origin not in self.origins():
            return f"websocket from origin {origin!r}; expected the studio's own page"
        if origin is not None and origin not in self.origins():
            return f"request from origin {origin!r}; expected the studio's own page"
        ok, _ = self._has_token(request)
        return None if ok else "no studio token; open the URL the orthosis studio command printed"


def _forbidden(why: str):
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    body = f"403 forbidden: {why}\n".encode()
    return Response(http.HTTPStatus.FORBIDDEN, "Forbidden",
                    Headers({"Content-Type": "text/plain; charset=utf-8", "Content-Length": str(len(body))}), body)


def _gated(process_request):
    def gate(connection, request):
        port = connection.local_address[1] if connection.local_address else None
        door = _DOORS.get(port) or (_PENDING[-1] if _PENDING else None)
        if door is None:                               # not a studio's port: as viser would
            return process_request(connection, request) if process_request else None
        why = door.check(request)
        if why is not None:
            door.refused += 1
            return _forbidden(why)
        response = process_request(connection, request) if process_request else None
        if response is not None and door._has_token(request)[1]:
            response.headers["Set-Cookie"] = f"{door.cookie}={door.token}; Path=/; HttpOnly; SameSite=Strict"
        return response

    return gate


def install() -> None:
    """Wrap websockets' ``serve`` as viser calls it, once per process."""
    global _INSTALLED
    with _LOCK:
        if _INSTALLED:
            return
        import websockets.asyncio.server as wss

        real_serve = wss.serve

        def serve(handler, host=None, port=None, *, process_request=None, **kwargs):
            return real_serve(handler, host, port, process_request=_gated(process_request), **kwargs)

        wss.serve = serve
        _INSTALLED = True


def pending(door: Door) -> None:
    """Guard whatever port the next server binds with ``door`` until :func:`open_door` names it, so no
    request gets through while the studio starts."""
    with _LOCK:
        _PENDING.append(door)


def open_door(door: Door, port: int) -> None:
    """Guard ``port`` (the one viser bound) with ``door``."""
    door.port = port
    with _LOCK:
        _DOORS[port] = door
        if door in _PENDING:
            _PENDING.remove(door)


def close_door(door: Door) -> None:
    with _LOCK:
        if door in _PENDING:
            _PENDING.remove(door)
        if _DOORS.get(door.port) is door:
            del _DOORS[door.port]
