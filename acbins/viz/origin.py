"""Who may talk to ``acbins view``: the Host and Origin checks of its HTTP and websocket server.

Binding 127.0.0.1 keeps other machines out, not other web pages: any page open in the user's
browser can open a websocket to ``ws://127.0.0.1:PORT`` (websockets are not bound by the
same-origin policy), and a page on a DNS-rebound name reaches the server with a foreign
``Host``. So every request viser's server answers (page files and the websocket handshake)
passes :meth:`OriginPolicy.refusal` first: the ``Host`` header must name the server by
``localhost``, ``127.0.0.1`` or ``[::1]`` with the port it listens on, or be one the user
allowed (``acbins view --allow-origin NAME[:PORT]``, e.g. the name of a machine it is served
from on purpose); an ``Origin`` header, where the browser sends one (always on a websocket
handshake), must be ``http(s)://`` one of those. Anything else gets ``403 Forbidden``.

viser has no hook for this, so :func:`install` routes the one call its server makes to
``websockets.asyncio.server.serve`` through :func:`_serve`, which wraps viser's own
``process_request`` with the check. The policy in force is the one given to the last
:func:`policy_for` (set while a viewer starts); the default allows the local names only.
"""

from __future__ import annotations

import contextlib
import http
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

LOCAL_NAMES = ("localhost", "127.0.0.1", "[::1]")


def _split(entry: str) -> tuple[str, str | None]:
    """``"http://Name:8080/"`` -> ``("name", "8080")``; ``"name"`` -> ``("name", None)``."""
    e = entry.strip().lower()
    for scheme in ("http://", "https://"):
        e = e.removeprefix(scheme)
    e = e.split("/", 1)[0]
    if e.startswith("["):  # [::1]:8080
        host, _, rest = e.partition("]")
        return host + "]", rest.removeprefix(":") or None
    host, _, port = e.partition(":")
    return host, port or None


@dataclass(frozen=True)
class OriginPolicy:
    """The names (``host`` or ``host:port``) allowed besides :data:`LOCAL_NAMES`; a name
    without a port is allowed with the server's own port."""

    extra: tuple[str, ...] = field(default_factory=tuple)

    def hosts(self, port: int) -> set[str]:
        """Every allowed ``Host`` header value (lower case) for a server on ``port``."""
        out = {f"{n}:{port}" for n in LOCAL_NAMES}
        for e in self.extra:
            h, p = _split(e)
            out.add(f"{h}:{p or port}")
        return out

    def refusal(self, headers: Any, port: int) -> str | None:
        """Why a request with ``headers`` (a mapping with ``.get``) is refused by a server on
        ``port``, or None when it is allowed."""
        hosts = self.hosts(port)
        host = (headers.get("Host") or "").strip().lower()
        if host and ":" not in host.rsplit("]", 1)[-1]:
            host = f"{host}:80"  # a Host without a port means the scheme's default
        if host not in hosts:
            return f"Host {host or '(none)'} is not this viewer's"
        origin = headers.get("Origin")
        if origin is not None:
            o = origin.strip().lower()
            scheme, sep, rest = o.partition("://")
            if not sep or scheme not in ("http", "https"):
                return f"Origin {origin} is not this viewer's"
            h, p = _split(rest)
            if f"{h}:{p or ('443' if scheme == 'https' else '80')}" not in hosts:
                return f"Origin {origin} is not this viewer's"
        return None


_lock = threading.Lock()
_policy = OriginPolicy()


@contextlib.contextmanager
def policy_for(allowed: Iterable[str] = ()) -> Iterator[OriginPolicy]:
    """Make ``OriginPolicy(allowed)`` the policy of the servers started inside the block (one
    block at a time: viewers start one after another)."""
    global _policy
    install()
    with _lock:
        _policy = OriginPolicy(tuple(allowed))
        try:
            yield _policy
        finally:
            _policy = OriginPolicy()


def guard(process_request: Callable | None, policy: OriginPolicy) -> Callable:
    """``process_request`` (viser's: serves the page files) behind ``policy``'s check."""

    def checked(connection, request):
        port = int(connection.local_address[1])
        why = policy.refusal(request.headers, port)
        if why is not None:
            connection.logger.info("acbins view refused a request: %s", why)
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"acbins view: {why}\n")
        return None if process_request is None else process_request(connection, request)

    return checked


class _Delegate:
    """An attribute proxy: ``overrides`` first, then the wrapped module's attributes."""

    def __init__(self, real: Any, overrides: dict[str, Any]) -> None:
        self._real, self._over = real, overrides

    def __getattr__(self, name: str) -> Any:
        return self._over[name] if name in self._over else getattr(self._real, name)


def _serve(handler, *args, process_request=None, **kwargs):
    import websockets.asyncio.server as ws

    return ws.serve(handler, *args, process_request=guard(process_request, _policy), **kwargs)


def install() -> None:
    """Route viser's server start through :func:`_serve` (once; only viser's module sees it)."""
    import websockets
    from viser.infra import _infra

    if isinstance(_infra.websockets, _Delegate):
        return
    server = _Delegate(websockets.asyncio.server, {"serve": _serve})
    aio = _Delegate(websockets.asyncio, {"server": server})
    _infra.websockets = _Delegate(websockets, {"asyncio": aio})


__all__ = ["LOCAL_NAMES", "OriginPolicy", "guard", "install", "policy_for"]
