"""A small fault-injecting HTTP/1.1 TCP proxy for the network-namespace test bed.

We have no `tc netem` and no iptables, so latency and loss are made here, between the hosts'
namespaces and the server. Run as a script inside a namespace:

    python faultproxy.py --listen 198.18.0.1:8643 --upstream 198.18.0.1:8642 --events FILE
        [--latency-ms 20] [--drop-every 9] [--hold-result-from 198.18.0.12 --release FILE]
        [--hold-jobs FILE --release FILE]

* latency: every chunk, in both directions, is forwarded ``--latency-ms`` late.
* loss: TCP never loses data, so a lost packet shows up to HTTP as a connection that dies.
  Every ``--drop-every``-th request seen by this proxy kills its connection, alternately
  *before* it reaches the server (the client's request is gone) and *after* the server
  answered (the server did the work, the client never hears of it) — the two cases a
  client must tell apart. The count is deterministic (no clock, no randomness). A ``drop``
  event names the request and, for a result post, its job ids (``job_ids``, else null).
* result posts: both ``POST .../jobs/<id>/result`` (one result) and ``POST .../jobs/results``
  (a batch, what ``modgait worker`` sends: the job ids are read from the JSON body, which is
  always read whole by its Content-Length first) count; a post's job ids are in its events.
* hold: the first result post from the given client address is forwarded up to half of its
  body and then held; the proxy appends a ``held`` event (``job_ids``: every result in it)
  and waits for the ``--release`` file (the test cuts the client's link meanwhile), then
  closes both sides, so the server sees a result post cut off mid-body. When any of those
  jobs' results comes through again (the client retrying), a ``posted_again`` event is
  appended with the ones it carries.
* hold jobs: result posts carrying any job id listed in the ``--hold-jobs`` file (written by
  the test while the proxy runs) are held whole, not forwarded, until ``--release`` exists;
  then they go on to the server intact (``held_job`` / ``forwarded_job`` events, ``job_ids``:
  the listed ones in the post, ``of``: how many results it carries). This keeps a trial
  leased to the host that re-claimed it for as long as a test needs.

Every fault is appended to ``--events`` as one JSON line, so a test can check it happened.
All waits are bounded; the proxy runs until it is killed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import socket
import threading
import time
from typing import Any

MAX_HEAD = 64 * 1024
MAX_BODY = 16 * 1024 * 1024
IO_TIMEOUT_S = 120.0  # a connection idle this long is dropped (no thread waits forever)
HOLD_MAX_S = 120.0
# one result (the job id in the path) and a batch of results (the job ids in the body)
RESULT_PATH = re.compile(rb"^POST /api/v1/jobs/([^/? ]+)/result[? ]")
RESULTS_PATH = re.compile(rb"^POST /api/v1/jobs/results[? ]")


def result_job_ids(head: bytes, body: bytes) -> list[str] | None:
    """The job ids whose results this request posts, in order; None when it posts none.
    A batch whose body is not the JSON we expect counts as a result post of no job."""
    match = RESULT_PATH.match(head)
    if match:
        return [match.group(1).decode("latin-1")]
    if not RESULTS_PATH.match(head):
        return None
    try:
        items = json.loads(body)["results"]
        return [str(item["job_id"]) for item in items if isinstance(item, dict) and "job_id" in item]
    except (ValueError, KeyError, TypeError):
        return []


class Proxy:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        host, port = args.upstream.rsplit(":", 1)
        self.upstream = (host, int(port))
        self.latency_s = args.latency_ms / 1000.0
        self.lock = threading.Lock()
        self.requests = 0
        self.held: set[str] | None = None  # the jobs whose result post was held

    # -- events -----------------------------------------------------------------------
    def event(self, kind: str, **fields: Any) -> None:
        line = json.dumps({"event": kind, "t": time.time(), **fields})
        with self.lock, open(self.args.events, "a", encoding="utf-8") as out:
            out.write(line + "\n")

    # -- serving ----------------------------------------------------------------------
    def serve(self) -> None:
        host, port = self.args.listen.rsplit(":", 1)
        lsock = socket.create_server((host, int(port)), reuse_port=False, backlog=128)
        self.event("listening", listen=self.args.listen, upstream=self.args.upstream)
        while True:
            client, addr = lsock.accept()
            threading.Thread(target=self.connection, args=(client, addr[0]), daemon=True).start()

    def connection(self, client: socket.socket, peer: str) -> None:
        client.settimeout(IO_TIMEOUT_S)
        upstream: socket.socket | None = None
        # set when the answer to the current request must be swallowed (loss "after")
        swallow = threading.Event()
        try:
            try:
                upstream = socket.create_connection(self.upstream, timeout=10)
            except OSError as exc:
                self.event("upstream_unreachable", peer=peer, error=str(exc))
                return
            upstream.settimeout(IO_TIMEOUT_S)
            threading.Thread(
                target=self.answers, args=(upstream, client, swallow), daemon=True
            ).start()
            buf = b""
            while True:
                head, body, buf = read_request(client, buf)
                if head is None:
                    return  # the client closed or sent garbage: nothing more to relay
                with self.lock:
                    self.requests += 1
                    n = self.requests
                line = head.split(b"\r\n", 1)[0].decode("latin-1")
                job_ids = result_job_ids(head, body)
                if self.args.drop_every and n % self.args.drop_every == 0:
                    when = "before" if (n // self.args.drop_every) % 2 else "after"
                    if when == "before":
                        self.event("drop", when="before", peer=peer, request=line, job_ids=job_ids)
                        return
                    swallow.set()
                    self.delay()
                    upstream.sendall(head + body)
                    self.event("drop", when="after", peer=peer, request=line, job_ids=job_ids)
                    # answers() closes both sides on the first byte of the answer
                    swallow_deadline = time.monotonic() + IO_TIMEOUT_S
                    while swallow.is_set() and time.monotonic() < swallow_deadline:
                        time.sleep(0.01)
                    return
                if job_ids and self.should_hold(peer, job_ids):
                    self.hold(upstream, head, body, peer, job_ids)
                    return
                again = [j for j in job_ids or () if self.held and j in self.held]
                if again:
                    self.event("posted_again", peer=peer, job_ids=again, of=len(job_ids or ()))
                listed = self.listed(job_ids or [])
                if listed:
                    self.event("held_job", peer=peer, job_ids=listed, of=len(job_ids or ()))
                    released = self.wait_release()
                    self.event("forwarded_job", peer=peer, job_ids=listed, released=released)
                self.delay()
                upstream.sendall(head + body)
        except OSError:
            return
        finally:
            for sock in (client, upstream):
                if sock is not None:
                    close(sock)

    def answers(self, upstream: socket.socket, client: socket.socket, swallow: threading.Event) -> None:
        """Relay the server's answers to the client (late by the latency)."""
        try:
            while True:
                data = upstream.recv(65536)
                if not data:
                    break
                if swallow.is_set():
                    break  # the answer is "lost": the connection dies with it
                self.delay()
                client.sendall(data)
        except OSError:
            pass
        finally:
            close(client)
            close(upstream)
            swallow.clear()

    def should_hold(self, peer: str, job_ids: list[str]) -> bool:
        if not self.args.hold_result_from or peer != self.args.hold_result_from:
            return False
        with self.lock:
            if self.held is not None:
                return False
            self.held = set(job_ids)
            return True

    def listed(self, job_ids: list[str]) -> list[str]:
        """Those of `job_ids` in the --hold-jobs file, while --release does not exist yet."""
        path = self.args.hold_jobs
        if not job_ids or not path or not os.path.exists(path) or os.path.exists(self.args.release):
            return []
        with open(path, encoding="utf-8") as f:
            wanted = set(f.read().split())
        return [j for j in job_ids if j in wanted]

    def wait_release(self) -> bool:
        deadline = time.monotonic() + HOLD_MAX_S
        while not os.path.exists(self.args.release) and time.monotonic() < deadline:
            time.sleep(0.02)
        return os.path.exists(self.args.release)

    def hold(self, upstream: socket.socket, head: bytes, body: bytes, peer: str, job_ids: list[str]) -> None:
        half = len(body) // 2
        upstream.sendall(head + body[:half])
        self.event("held", peer=peer, job_ids=job_ids, sent=half, of=len(body))
        released = self.wait_release()
        # the rest of the body never arrives: the server sees the post cut off mid-body
        self.event("cut", peer=peer, job_ids=job_ids, released=released)

    def delay(self) -> None:
        if self.latency_s:
            time.sleep(self.latency_s)


def read_request(sock: socket.socket, buf: bytes) -> tuple[bytes | None, bytes, bytes]:
    """One whole HTTP/1.1 request (head, body) from the stream, and what follows it."""
    while b"\r\n\r\n" not in buf:
        if len(buf) > MAX_HEAD:
            return None, b"", b""
        data = sock.recv(65536)
        if not data:
            return None, b"", b""
        buf += data
    end = buf.index(b"\r\n\r\n") + 4
    head, rest = buf[:end], buf[end:]
    length = 0
    for header in head.split(b"\r\n")[1:]:
        name, _, value = header.partition(b":")
        if name.strip().lower() == b"content-length":
            try:
                length = int(value.strip())
            except ValueError:
                return None, b"", b""
    if length > MAX_BODY:
        return None, b"", b""
    while len(rest) < length:
        data = sock.recv(65536)
        if not data:
            return None, b"", b""
        rest += data
    return head, rest[:length], rest[length:]


def close(sock: socket.socket) -> None:
    with contextlib.suppress(OSError):
        sock.shutdown(socket.SHUT_RDWR)
    sock.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", required=True, help="HOST:PORT to accept clients on")
    parser.add_argument("--upstream", required=True, help="HOST:PORT of the server")
    parser.add_argument("--events", required=True, help="JSON-lines file of the faults made")
    parser.add_argument("--latency-ms", type=float, default=0.0)
    parser.add_argument("--drop-every", type=int, default=0, help="kill every Nth request's connection")
    parser.add_argument("--hold-result-from", default=None, help="client address whose first result post is held")
    parser.add_argument("--hold-jobs", default="", help="file of job ids whose result posts are held whole")
    parser.add_argument("--release", default="", help="file whose appearance ends the holds")
    Proxy(parser.parse_args()).serve()


if __name__ == "__main__":
    main()
