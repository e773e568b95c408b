"""Which ``Host`` names the server answers (a defence against DNS rebinding).

A page on another site can make a browser send requests to a loopback server: it points a
name of its own at 127.0.0.1 (DNS rebinding), and the browser then treats the server as
that site's, answers included. The request still names the attacker's host in ``Host``, so
the server answers only names it knows to be its own: the loopback names always, and with
a token the public names it was given (``PUBLIC_HOSTS``, ``modgait server --public-host``).
A server with a token and no public name answers any name: workers reach it by whatever
name their network gives it, and a browser cannot add the bearer token to another site's
requests. As Django's ``ALLOWED_HOSTS`` does, any other name is a ``400``.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable

from flask import Flask, current_app, request

from .errors import ApiError

LOOPBACK_NAMES = frozenset({"localhost", "localhost.localdomain", "ip6-localhost", "ip6-loopback"})


def host_name(header: str) -> str:
    """The name of a ``Host`` header without its port, lower case (``[::1]:8642`` -> ``::1``)."""
    header = header.strip().lower().rstrip(".")
    if header.startswith("["):  # an IPv6 literal, maybe with a port
        return header[1:].split("]", 1)[0]
    name, _, port = header.rpartition(":")
    return name if name and port.isdigit() and ":" not in name else header


def is_loopback_name(name: str) -> bool:
    """``localhost`` (and its ``*.localhost`` names, RFC 6761) or a loopback address."""
    if name in LOOPBACK_NAMES or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def host_allowed(header: str | None, *, token: bool, public_hosts: Iterable[str]) -> bool:
    """May a request naming ``header`` in ``Host`` be served?"""
    if not header:
        return False  # HTTP/1.1 requires it; a client without one is not a browser we serve
    name = host_name(header)
    if is_loopback_name(name):
        return True
    if not token:
        return False  # no token: loopback only, so only a rebinding page names anything else
    public = {host_name(host) for host in public_hosts}
    return not public or name in public


def register_host_check(app: Flask) -> None:
    """Refuse requests for a ``Host`` the server does not answer, before any route runs."""

    @app.before_request
    def _check_host() -> None:
        config = current_app.config
        if not host_allowed(request.headers.get("Host"), token=bool(config["TOKEN"]), public_hosts=config["PUBLIC_HOSTS"]):
            raise ApiError(400, "invalid_host", "this server does not answer that Host name (see modgait server --public-host)")
