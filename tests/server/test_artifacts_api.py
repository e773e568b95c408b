"""Artifacts: PUT raw bytes, GET them back with their type, list with sizes."""

from __future__ import annotations

import pytest

GIF = b"GIF89a\x01\x00\x01\x00\x00\x00\x00;"


def test_put_get_list(client, make_run):
    run = make_run()
    url = f"/api/v1/runs/{run['id']}/artifacts/best.gif"
    resp = client.put(url, data=GIF, content_type="image/gif")
    assert resp.status_code == 201 and resp.json["size"] == len(GIF) and resp.json["content_type"] == "image/gif"
    got = client.get(url)
    assert got.status_code == 200 and got.data == GIF and got.mimetype == "image/gif"
    assert got.headers["X-Content-Type-Options"] == "nosniff"
    client.put(f"/api/v1/runs/{run['id']}/artifacts/curve.csv", data=b"g,best\n0,1\n", content_type="text/csv; charset=utf-8")
    listing = client.get(f"/api/v1/runs/{run['id']}/artifacts").json["artifacts"]
    assert [(a["name"], a["size"], a["content_type"]) for a in listing] == [
        ("best.gif", len(GIF), "image/gif"), ("curve.csv", 11, "text/csv")
    ]


@pytest.mark.parametrize("name", ["..", ".", "a%2F..%2Fb", "x" * 65, "bad name.gif", "..%2F..%2Fetc%2Fpasswd"])
def test_bad_names(client, make_run, error_of, name):
    run = make_run()
    resp = client.put(f"/api/v1/runs/{run['id']}/artifacts/{name}", data=GIF, content_type="image/gif")
    assert resp.status_code in (400, 404)
    error_of(resp, resp.status_code)


def test_bad_type_size_and_ids(app, client, make_run, error_of):
    run = make_run()
    url = f"/api/v1/runs/{run['id']}/artifacts/x.html"
    error_of(client.put(url, data=b"<script>", content_type="text/html"), 415, "unsupported_media_type")
    app.config["MAX_ARTIFACT_BYTES"] = 100
    error_of(client.put(url, data=b"x" * 101, content_type="image/png"), 413, "payload_too_large")
    error_of(client.get(f"/api/v1/runs/{run['id']}/artifacts/missing.gif"), 404, "not_found")
    error_of(client.put("/api/v1/runs/0123abcd/artifacts/a.gif", data=GIF, content_type="image/gif"), 404, "not_found")


def test_twenty_megabytes_fit(client, make_run):
    run = make_run()
    blob = b"\x89PNG" + b"\x00" * (20 * 1024 * 1024 - 4)
    url = f"/api/v1/runs/{run['id']}/artifacts/big.png"
    assert client.put(url, data=blob, content_type="image/png").status_code == 201
    assert client.get(url).data == blob


def test_over_twenty_megabytes_is_413(client, make_run, error_of):
    run = make_run()
    blob = b"\x00" * (20 * 1024 * 1024 + 1)
    error_of(client.put(f"/api/v1/runs/{run['id']}/artifacts/big.png", data=blob, content_type="image/png"), 413, "payload_too_large")
