"""Store contract: artifacts."""

from __future__ import annotations

import os

import pytest
from modgait.server.store import NotFound


def test_put_get_list_replace(store, make_run):
    run = make_run()
    meta = store.put_artifact(run["id"], "best.gif", "image/gif", b"GIF89a...")
    assert meta["name"] == "best.gif" and meta["size"] == 9 and meta["content_type"] == "image/gif"
    got_meta, data = store.get_artifact(run["id"], "best.gif")
    assert data == b"GIF89a..." and got_meta["size"] == 9
    store.put_artifact(run["id"], "curve.csv", "text/csv", b"a,b\n1,2\n")
    store.put_artifact(run["id"], "best.gif", "image/gif", b"GIF89b")
    assert store.get_artifact(run["id"], "best.gif")[1] == b"GIF89b"
    listing = store.list_artifacts(run["id"])
    assert [(a["name"], a["size"]) for a in listing] == [("best.gif", 6), ("curve.csv", 8)]


def test_large_artifact_round_trips(store, make_run):
    run = make_run()
    blob = os.urandom(9 * 1024 * 1024 + 17)  # spans several MongoDB chunks
    store.put_artifact(run["id"], "big.png", "image/png", blob)
    assert store.get_artifact(run["id"], "big.png")[1] == blob
    store.put_artifact(run["id"], "big.png", "image/png", b"small")
    assert store.get_artifact(run["id"], "big.png")[1] == b"small"


def test_empty_artifact(store, make_run):
    run = make_run()
    store.put_artifact(run["id"], "empty.json", "application/json", b"")
    assert store.get_artifact(run["id"], "empty.json")[1] == b""


def test_unknown(store, make_run):
    run = make_run()
    with pytest.raises(NotFound):
        store.get_artifact(run["id"], "missing.gif")
    with pytest.raises(NotFound):
        store.put_artifact("nope", "a.gif", "image/gif", b"x")
    with pytest.raises(NotFound):
        store.list_artifacts("nope")


def test_a_run_has_an_artifact_quota(store_factory, backend, spec_factory):
    """Issue 33, item 6: no artifact quota per run (20 MB each, any number of them)."""
    from modgait.server.store import Conflict

    store = store_factory(backend, max_run_artifact_bytes=100, max_run_artifacts=3)
    run = store.create_run(spec_factory())
    store.put_artifact(run["id"], "a", "text/plain", b"x" * 60)
    with pytest.raises(Conflict) as info:
        store.put_artifact(run["id"], "b", "text/plain", b"x" * 41)  # 101 bytes in all
    assert info.value.code == "artifact_quota"
    store.put_artifact(run["id"], "a", "text/plain", b"x" * 90)  # a replacement frees its old size first
    store.put_artifact(run["id"], "b", "text/plain", b"x" * 10)
    store.put_artifact(run["id"], "c", "text/plain", b"")
    with pytest.raises(Conflict):
        store.put_artifact(run["id"], "d", "text/plain", b"")  # a fourth
    assert [a["name"] for a in store.list_artifacts(run["id"])] == ["a", "b", "c"]
    other = store.create_run(spec_factory())
    store.put_artifact(other["id"], "a", "text/plain", b"x" * 100)  # per run
