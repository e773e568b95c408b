"""The Host allow-list (server/hosts.py): against DNS rebinding (issue 33, item 5)."""

from __future__ import annotations

import pytest
from modgait.server import create_app
from modgait.server.hosts import host_allowed, host_name

TOKEN = "tok-hosts-0123456789"


@pytest.mark.parametrize(("header", "name"), [
    ("localhost:8642", "localhost"), ("LOCALHOST", "localhost"), ("[::1]:8642", "::1"), ("[::1]", "::1"),
    ("127.0.0.1:80", "127.0.0.1"), ("lab.example.org.", "lab.example.org"), ("::1", "::1"),
])  # fmt: skip
def test_host_names_lose_their_port(header, name):
    assert host_name(header) == name


def test_without_a_token_only_loopback_names_are_answered():
    for header in ("localhost", "127.0.0.1:8642", "127.9.9.9", "[::1]:8642", "app.localhost:8642"):
        assert host_allowed(header, token=False, public_hosts=()), header
    for header in ("attacker.example", "attacker.example:8642", "127.0.0.1.attacker.example", "0.0.0.0", "", None):
        assert not host_allowed(header, token=False, public_hosts=("attacker.example",)), header


def test_with_a_token_the_public_names_too():
    assert host_allowed("lab-3:8642", token=True, public_hosts=())  # none given: any
    public = ("modgait.lab.example.org", "10.0.0.5")
    for header in ("modgait.lab.example.org", "MODGAIT.lab.example.org:443", "10.0.0.5:8642", "localhost"):
        assert host_allowed(header, token=True, public_hosts=public), header
    assert not host_allowed("attacker.example", token=True, public_hosts=public)


def test_a_rebound_name_gets_400_on_every_route(tmp_path, error_of):
    client = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"}).test_client()
    for path in ("/api/v1/health", "/api/v1/runs", "/"):
        error_of(client.get(path, headers={"Host": "attacker.example:8642"}), 400, "invalid_host")
    resp = client.post("/api/v1/runs", json={"problem": {"kind": "benchmark", "function": "sphere", "dimension": 1}},
                       headers={"Host": "attacker.example"})  # fmt: skip
    error_of(resp, 400, "invalid_host")
    assert client.get("/api/v1/runs").json["runs"] == []  # nothing was created
    assert client.get("/api/v1/health", headers={"Host": "127.0.0.1:8642"}).status_code == 200


def test_with_a_token_and_public_hosts_others_are_refused(tmp_path, error_of):
    app = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db", "TOKEN": TOKEN, "PUBLIC_HOSTS": ("lab.example.org",)})
    auth = {"Authorization": f"Bearer {TOKEN}"}
    client = app.test_client()
    assert client.get("/api/v1/runs", headers={**auth, "Host": "lab.example.org"}).status_code == 200
    error_of(client.get("/api/v1/runs", headers={**auth, "Host": "other.example.org"}), 400, "invalid_host")
