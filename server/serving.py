"""HTTP serving for ``modgait server``: gunicorn runs and supervises the processes, waitress
does the network I/O inside each.

gunicorn's ``gthread`` worker hands a connection to a thread as soon as it sends a byte, and
that thread then reads the request: a client that trickles its headers holds a thread, and a
few hundred of them froze the server. waitress reads every request, headers and body, in
one I/O loop (``poll``) and gives only complete requests to its thread pool, so a slow or
idle connection costs a socket and a buffer, never a thread. waitress already closes
connections that go silent (``channel_timeout``) and bounds header and body sizes; this
module adds what it lacks and nginx has (``client_header_timeout``, ``client_body_timeout``,
``limit_conn``): a deadline to read a request, and a cap on the connections of one client
address. gunicorn stays the process manager: ``--http-procs`` processes share one listening
socket, are restarted if they die, and stop gracefully on SIGTERM.
"""

from __future__ import annotations

import collections
import json
import logging
import os
import resource
import time
from dataclasses import dataclass
from typing import Any

from gunicorn.workers.base import Worker
from waitress import wasyncore
from waitress.adjustments import Adjustments
from waitress.channel import HTTPChannel
from waitress.server import TcpWSGIServer
from waitress.task import ErrorTask, ThreadedTaskDispatcher

from .errors import HTTP_CODES, error_body

log = logging.getLogger("modgait.server.http")
# file descriptors kept for the store, logs and temporary files when sizing connection_limit
RESERVED_FDS = 128
LOOP_TIMEOUT_S = 0.5  # how often the I/O loop checks for shutdown and tells gunicorn it lives


@dataclass(frozen=True)
class ServingLimits:
    """What one client may hold; 0 for ``conns_per_addr`` means no cap."""

    header_timeout_s: float = 10.0  # from a request's first byte to the end of its headers
    body_timeout_s: float = 60.0  # from the end of the headers to the end of the body
    idle_timeout_s: int = 30  # a connection with nothing in flight that sends nothing
    conns_per_addr: int = 256  # open connections of one client address, per process
    max_body_bytes: int = 1 << 30  # refused with 413 by waitress before any thread sees it


def error_json(status: int, message: str) -> bytes:
    return json.dumps(error_body(HTTP_CODES.get(status, "bad_request"), message)).encode()


def request_timeout_answer(message: str) -> bytes:
    """408 (nginx answers a request not read in time so too); the connection is then closed."""
    body = error_json(408, message)
    head = (f"HTTP/1.1 408 Request Timeout\r\nContent-Type: application/json\r\nContent-Length: {len(body)}\r\n"
            "Connection: close\r\n\r\n")
    return head.encode() + body


class JsonErrorTask(ErrorTask):
    """waitress' own refusals (a body over the limit: 413, headers over 256 KB: 431, a
    malformed request: 400) in the contract's error JSON instead of waitress' text."""

    def execute(self) -> None:
        error = self.request.error
        body = error_json(error.code, f"{error.reason}: {error.body}")
        self.status = f"{error.code} {error.reason}"
        self.response_headers.append(("Content-Type", "application/json"))
        self.set_close_on_finish()
        self.content_length = len(body)
        self.write(body)


class GuardedChannel(HTTPChannel):
    """A waitress connection that times the reading of each request."""

    error_task_class = JsonErrorTask

    client = ""
    counted = False  # included in the server's per-address count
    _timed: Any = None  # the partial request being timed (a waitress parser)
    request_started = 0.0
    headers_done = 0.0  # 0 until the timed request's headers are complete

    def __init__(self, server: GuardedServer, sock: Any, addr: Any, adj: Adjustments, map: Any = None) -> None:
        super().__init__(server, sock, addr, adj, map=map)
        self.client = addr[0] if isinstance(addr, tuple) else str(addr)
        server.count_open(self)

    def received(self, data: bytes) -> bool:
        result = super().received(data)
        request, now = self.request, time.time()
        if request is None:  # every request in ``data`` was complete
            self._timed = None
        else:
            if request is not self._timed:
                self._timed, self.request_started, self.headers_done = request, now, 0.0
            if request.headers_finished and not self.headers_done:
                self.headers_done = now
        return result

    def read_overdue(self, now: float, limits: ServingLimits) -> str | None:
        """"headers" or "body" when the request being read is past its deadline."""
        if self._timed is None or self.request is not self._timed or self.requests:
            return None  # nothing being read, or (pipelining) a request is still served
        if not self.headers_done:
            return "headers" if now - self.request_started > limits.header_timeout_s else None
        return "body" if now - self.headers_done > limits.body_timeout_s else None

    def answer_timeout(self, message: str) -> None:
        """408 and close, from the I/O loop (no task is running on this channel)."""
        answer = request_timeout_answer(message)
        with self.outbuf_lock:
            self.outbufs[-1].append(answer)
            self.current_outbuf_count += len(answer)
            self.total_outbufs_len += len(answer)
        self.request = self._timed = None
        self.close_when_flushed = True

    def del_channel(self, map: Any = None) -> None:
        super().del_channel(map)
        if self.counted:
            self.counted = False
            self.server.count_closed(self)


class GuardedServer(TcpWSGIServer):
    """waitress' TCP server with the request deadlines and the per-address cap."""

    channel_class = GuardedChannel

    def __init__(self, *args: Any, limits: ServingLimits, **kwargs: Any) -> None:
        self.limits = limits
        self.open_by_client: collections.Counter[str] = collections.Counter()
        self.capped: set[str] = set()  # addresses at their cap (logged once until they drop)
        super().__init__(*args, **kwargs)

    def accept(self) -> tuple[Any, Any] | None:
        pair = super().accept()
        if pair is None or not self.limits.conns_per_addr:
            return pair
        conn, addr = pair
        client = addr[0] if isinstance(addr, tuple) else str(addr)
        if self.open_by_client[client] >= self.limits.conns_per_addr:
            conn.close()  # before any byte is read: costs this process nothing more
            if client not in self.capped:
                self.capped.add(client)
                log.warning("refusing connections from %s: it has %d open, the cap per address (--conns-per-addr)",
                            client, self.limits.conns_per_addr)
            return None
        return pair

    def count_open(self, channel: GuardedChannel) -> None:
        self.open_by_client[channel.client] += 1
        channel.counted = True

    def count_closed(self, channel: GuardedChannel) -> None:
        self.open_by_client[channel.client] -= 1
        if self.open_by_client[channel.client] <= 0:
            del self.open_by_client[channel.client]
        if channel.client in self.capped and self.open_by_client[channel.client] < self.limits.conns_per_addr:
            self.capped.discard(channel.client)
            log.info("accepting connections from %s again (%d open)", channel.client, self.open_by_client[channel.client])

    def maintenance(self, now: float) -> None:
        super().maintenance(now)  # closes connections silent for longer than channel_timeout
        for channel in list(self.active_channels.values()):
            overdue = channel.read_overdue(now, self.limits) if isinstance(channel, GuardedChannel) else None
            if overdue:
                limit = self.limits.header_timeout_s if overdue == "headers" else self.limits.body_timeout_s
                message = f"request {overdue} not received within {limit:g} s"
                log.info("closing connection from %s: %s (408)", channel.client, message)
                channel.answer_timeout(message)


def build_servers(
    app: Any, sockets: list[Any], *, threads: int, backlog: int, limits: ServingLimits
) -> tuple[dict[int, Any], ThreadedTaskDispatcher, list[GuardedServer]]:
    """waitress servers on listening ``sockets``, sharing one socket map (to run with
    ``wasyncore.loop``) and one pool of ``threads`` request threads."""
    adj = Adjustments(
        sockets=sockets,
        threads=threads,
        backlog=backlog,
        connection_limit=connection_limit(),
        channel_timeout=limits.idle_timeout_s,
        cleanup_interval=1,  # how often deadlines are checked: timeouts are late by <= 1 s
        max_request_body_size=limits.max_body_bytes,
        asyncore_use_poll=True,  # select() fails past 1024 descriptors
        expose_tracebacks=False,
        ident="modgait",
    )
    socket_map: dict[int, Any] = {}
    dispatcher = ThreadedTaskDispatcher()
    dispatcher.set_thread_count(threads)
    servers = [
        GuardedServer(app, socket_map, _sock=sock, dispatcher=dispatcher, adj=adj, bind_socket=False,
                      sockinfo=(sock.family, sock.type, sock.proto, sock.getsockname()), limits=limits)
        for sock in sockets
    ]  # fmt: skip
    return socket_map, dispatcher, servers


def connection_limit() -> int:
    """Open connections per process: as many as the file descriptor limit allows."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft != resource.RLIM_INFINITY and (hard == resource.RLIM_INFINITY or soft < hard):
        # the soft limit is often 1024 while the hard one is far above: take what is allowed
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (hard, hard))
            soft = hard
        except (ValueError, OSError):
            pass
    if soft == resource.RLIM_INFINITY:
        soft = 65536
    return max(64, soft - RESERVED_FDS)


class WaitressWorker(Worker):
    """A gunicorn worker process whose HTTP I/O is waitress' (see the module's docstring).

    ``--threads`` (gunicorn's ``threads`` setting) is the size of waitress' request thread
    pool. Subclass it with ``limits`` set (``worker_class``) to change the limits."""

    limits = ServingLimits()

    def run(self) -> None:
        socket_map, dispatcher, servers = build_servers(
            self.wsgi, [listener.sock for listener in self.sockets], threads=self.cfg.threads,
            backlog=self.cfg.backlog, limits=self.limits,
        )  # fmt: skip
        try:
            while self.alive:
                self.notify()
                if os.getppid() != self.ppid:
                    self.log.info("parent changed, shutting down: %s", self)
                    break
                wasyncore.loop(timeout=LOOP_TIMEOUT_S, map=socket_map, use_poll=True, count=1)
            self._drain(servers, socket_map)
        finally:
            dispatcher.shutdown(cancel_pending=True, timeout=1)
            wasyncore.close_all(socket_map)

    def _drain(self, servers: list[GuardedServer], socket_map: dict[int, Any]) -> None:
        """Graceful stop: accept nothing more, answer the waiting long polls now, and let
        requests in flight finish for up to gunicorn's ``graceful_timeout``. A kept-alive
        connection is closed as soon as it has no request in flight: otherwise workers'
        next claims keep arriving on it and the stop always takes the whole timeout (and a
        ``docker stop``'s grace ends in SIGKILL). A client whose next request finds it
        closed connects again, to another server process or to the restarted server."""
        for server in servers:
            server.accepting = False
        state = getattr(self.wsgi, "extensions", {}).get("modgait")
        if state is not None:
            state.end_long_polls()
        deadline = time.monotonic() + self.cfg.graceful_timeout
        while time.monotonic() < deadline and _close_idle_channels(servers):
            self.notify()
            wasyncore.loop(timeout=LOOP_TIMEOUT_S, map=socket_map, use_poll=True, count=1)


def _close_idle_channels(servers: list[GuardedServer]) -> bool:
    """Mark every connection with nothing in flight to be closed (waitress closes it at
    its next write turn, reading nothing more); True while some connection is still busy:
    a request queued or being read, or an answer not yet sent."""
    busy = False
    for server in servers:
        for ch in list(server.active_channels.values()):
            if getattr(ch, "requests", None) or getattr(ch, "request", None) is not None or getattr(ch, "total_outbufs_len", 0):
                busy = True
            else:
                ch.will_close = True
    return busy


def worker_class(limits: ServingLimits) -> type[WaitressWorker]:
    """The gunicorn ``worker_class`` that serves with these limits (inherited by the forked
    worker processes, so nothing is serialised)."""
    return type("ModgaitWorker", (WaitressWorker,), {"limits": limits})
