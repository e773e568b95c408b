"""modgait.server.serving in-process: waitress' I/O loop with the request deadlines and the
per-address cap, on a free loopback port, in front of a tiny WSGI app."""

from __future__ import annotations

import contextlib
import http.client
import json
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

import pytest
from modgait.server.serving import ServingLimits, build_servers
from waitress import wasyncore

# generous: the deadlines under test are 0.5-1 s, and the loop checks them once a second
CLOSE_WITHIN_S = 30.0


def app(environ, start_response):
    length = int(environ.get("CONTENT_LENGTH") or 0)
    body = environ["wsgi.input"].read(length) if length else b""
    start_response("200 OK", [("Content-Type", "text/plain"), ("Content-Length", str(len(body) + 2))])
    return [b"ok" + body]


@contextmanager
def serving(limits: ServingLimits, threads: int = 4) -> Iterator[int]:
    """The loop that WaitressWorker.run runs, in a thread; yields the port."""
    listener = socket.create_server(("127.0.0.1", 0))
    socket_map, dispatcher, _servers = build_servers(app, [listener], threads=threads, backlog=128, limits=limits)
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            wasyncore.loop(timeout=0.1, map=socket_map, use_poll=True, count=1)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield listener.getsockname()[1]
    finally:
        stop.set()
        thread.join(timeout=10)
        dispatcher.shutdown(cancel_pending=True, timeout=1)
        wasyncore.close_all(socket_map)


def connect(port: int, source: str = "127.0.0.1") -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=CLOSE_WITHIN_S, source_address=(source, 0))
    return sock


def get(port: int, source: str = "127.0.0.1") -> bytes:
    with connect(port, source) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        return read_all(sock)


def read_all(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection."""
    chunks = []
    while chunk := sock.recv(65536):
        chunks.append(chunk)
    return b"".join(chunks)


def error_of(answer: bytes) -> dict:
    """The contract's error JSON of a raw HTTP answer."""
    return json.loads(answer.split(b"\r\n\r\n", 1)[1])["error"]


def test_partial_headers_are_answered_408_and_closed():
    with serving(ServingLimits(header_timeout_s=0.5)) as port, connect(port) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n")  # never the blank line
        answer = read_all(sock)  # returns once the server closes it (socket timeout: 30 s)
    assert answer.startswith(b"HTTP/1.1 408 ")
    assert error_of(answer) == {"code": "request_timeout", "message": "request headers not received within 0.5 s",
                                "details": None}  # fmt: skip


def test_waitress_refusals_are_the_contracts_error_json():
    with serving(ServingLimits(max_body_bytes=1000)) as port, connect(port) as sock:
        sock.sendall(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 5000\r\n\r\n")  # refused before the body
        answer = read_all(sock)
    assert answer.startswith(b"HTTP/1.1 413 ") and b"Content-Type: application/json" in answer
    assert error_of(answer)["code"] == "payload_too_large"


def test_trickled_headers_do_not_reset_the_header_deadline():
    """One line every 0.2 s keeps the connection active (the idle timeout never fires), but
    the headers are still due within the deadline from the first byte."""
    with serving(ServingLimits(header_timeout_s=1.0, idle_timeout_s=3600)) as port, connect(port) as sock:
        sock.sendall(b"GET / HTTP/1.1\r\n")
        sock.settimeout(0.2)
        answer, deadline = b"", time.monotonic() + CLOSE_WITHIN_S
        while time.monotonic() < deadline:
            try:
                sock.sendall(b"X-Slow: 1\r\n")
                chunk = sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:  # reset by the closed end
                break
            answer += chunk
            if not chunk:
                break
    assert answer.startswith(b"HTTP/1.1 408 "), answer


def test_a_body_not_sent_in_time_is_answered_408():
    with serving(ServingLimits(body_timeout_s=0.5)) as port, connect(port) as sock:
        sock.sendall(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n0123456789")
        answer = read_all(sock)
    assert answer.startswith(b"HTTP/1.1 408 ")
    assert error_of(answer)["message"] == "request body not received within 0.5 s"


def test_a_kept_alive_connection_between_requests_is_not_timed():
    """The header deadline runs from a request's first byte, not from the last answer."""
    with serving(ServingLimits(header_timeout_s=0.5, idle_timeout_s=3600)) as port:
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=CLOSE_WITHIN_S)
        for i in range(2):
            conn.request("POST", "/", body=b"abc")
            assert conn.getresponse().read() == b"okabc"
            if i == 0:
                time.sleep(1.5)  # past the header deadline, with nothing sent
        conn.close()


def test_slow_connections_hold_no_thread():
    """With 2 request threads, 20 connections that never finish their headers do not keep
    a complete request from being served (gunicorn's gthread gave each a thread)."""
    with serving(ServingLimits(header_timeout_s=3600), threads=2) as port, ExitStack() as stack:
        for _ in range(20):
            stack.enter_context(connect(port)).sendall(b"GET / HTTP/1.1\r\nHost: x\r\nX-Slow: 1\r\n")
        assert get(port).endswith(b"ok")


def test_connections_over_the_cap_of_an_address_are_closed():
    with serving(ServingLimits(conns_per_addr=3)) as port, ExitStack() as stack:
        held = [stack.enter_context(connect(port, "127.0.0.2")) for _ in range(3)]
        for sock in held:
            sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n")  # open, and not finished
        with connect(port, "127.0.0.2") as extra:
            extra.sendall(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
            # closed unanswered (or reset, as the request it sent was never read)
            with contextlib.suppress(ConnectionResetError):
                assert read_all(extra) == b""
        assert get(port, "127.0.0.1").endswith(b"ok")  # other addresses are not capped
        held[0].close()
        # the count drops once the server has seen the close: retry until it has
        for _ in range(100):
            try:
                if get(port, "127.0.0.2").endswith(b"ok"):
                    break
            except ConnectionResetError:
                pass
            time.sleep(0.05)
        else:
            pytest.fail("the address stayed capped after one of its connections closed")


def test_no_cap_when_zero():
    with serving(ServingLimits(conns_per_addr=0)) as port, ExitStack() as stack:
        for _ in range(20):
            stack.enter_context(connect(port, "127.0.0.2")).sendall(b"GET / HTTP/1.1\r\n")
        assert get(port, "127.0.0.2").endswith(b"ok")
