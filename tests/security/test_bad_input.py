"""Bad input gets the contract's error JSON with a 4xx status: never a 500, never a trace.

Each case is (what, method, path, request arguments, allowed statuses). Paths may use
{run}, {ev}, {job} and {done} for ids that exist. Every answer must be the error JSON
`{"error": {"code", "message", "details"}}` without a stack trace; after all of them the
data seeded in the server is unchanged.
"""

from __future__ import annotations

from typing import Any

import pytest

J = {"Content-Type": "application/json"}
MB = 1024 * 1024


def raw(text: str | bytes) -> dict[str, Any]:
    return {"data": text.encode() if isinstance(text, str) else text, "headers": J}


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


GOOD_RUN = {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 3}}


def run_with(**fields: Any) -> dict[str, Any]:
    return {"json": {**GOOD_RUN, **fields}}


CASES: list[tuple[str, str, str, dict[str, Any], set[int]]] = [
    # ---- malformed JSON / wrong media type
    ("truncated json", "POST", "/runs", raw('{"problem": {"kind": "benchmark"'), {400}),
    ("not json", "POST", "/runs", raw("problem=sphere"), {400}),
    ("invalid utf-8", "POST", "/runs", raw(b'{"name": "\xff\xfe"}'), {400}),
    ("empty body", "POST", "/runs", raw(b""), {400}),
    ("json array", "POST", "/runs", raw("[]"), {400}),
    ("json null", "POST", "/jobs/claim", raw("null"), {400}),
    ("deeply nested", "POST", "/runs", raw('{"problem": ' + nested(100_000) + "}"), {400, 413}),
    ("deeply nested metrics", "POST", "/jobs/{job}/result",
     raw('{"worker_id": "w-sec-0", "fitness": 1.0, "metrics": {"a": ' + nested(50_000) + "}}"), {400, 413}),
    ("form media type", "POST", "/runs", {"data": b"a=1", "headers": {"Content-Type": "application/x-www-form-urlencoded"}}, {400, 415}),
    ("no media type", "POST", "/jobs/claim", {"data": b'{"worker_id": "w"}'}, {400, 415}),
    ("patch malformed", "PATCH", "/runs/{run}", raw("{status: cancelled}"), {400}),
    # ---- wrong types
    ("trials as string", "POST", "/runs", run_with(trials="3"), {400}),
    ("trials as bool", "POST", "/runs", run_with(trials=True), {400}),
    ("seed as float", "POST", "/runs", run_with(seed=1.5), {400}),
    ("seed too big", "POST", "/runs", run_with(seed=10**30), {400}),
    ("name as number", "POST", "/runs", run_with(name=123), {400}),
    ("problem as string", "POST", "/runs", {"json": {"problem": "sphere"}}, {400}),
    ("unknown algorithm", "POST", "/runs", run_with(algorithm={"name": "sgd"}), {400}),
    ("budget as string", "POST", "/runs", run_with(budget={"max_evaluations": "many"}), {400}),
    ("unknown field", "POST", "/runs", run_with(owner="me"), {400}),
    ("unknown problem kind", "POST", "/runs", {"json": {"problem": {"kind": "chess"}}}, {400}),
    ("dimension 0", "POST", "/runs", {"json": {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 0}}}, {400}),
    ("robot preset unknown", "POST", "/runs", {"json": {"problem": {"kind": "locomotion", "robot": {"preset": "dragon"}}}}, {400}),
    ("generation as string", "POST", "/runs/{run}/evaluations", {"json": {"generation": "1", "params": [[0, 0, 0]]}}, {400}),
    ("generation huge", "POST", "/runs/{run}/evaluations", {"json": {"generation": 2**64, "params": [[0, 0, 0]]}}, {400}),
    ("budget huge", "POST", "/runs", run_with(budget={"max_evaluations": 2**64}), {400}),
    ("options huge int", "POST", "/runs", run_with(algorithm={"name": "ga", "options": {"population_size": 2**70}}), {400}),
    # an integer beyond 64 bits is stored as a double; beyond a double's range it is refused
    ("metrics huge int", "POST", "/jobs/{job}/result", {"json": {"worker_id": "w-sec-0", "fitness": 1.0, "metrics": {"steps": 10**400}}}, {400}),
    ("legacy optim_run huge", "POST", "/post_params", {"json": {"params": [0.1], "optim_problem": "p", "optim_run": 2**64}, "legacy": True}, {400}),
    ("patch generation huge", "PATCH", "/runs/{run}", {"json": {"generation": 2**63}}, {400}),
    ("patch status unknown", "PATCH", "/runs/{run}", {"json": {"status": "exploded"}}, {400}),
    ("patch nothing", "PATCH", "/runs/{run}", {"json": {}}, {400}),
    ("claim max_jobs string", "POST", "/jobs/claim", {"json": {"worker_id": "w", "max_jobs": "4"}}, {400}),
    ("claim max_jobs huge", "POST", "/jobs/claim", {"json": {"worker_id": "w", "max_jobs": 10**9}}, {400}),
    ("claim negative wait", "POST", "/jobs/claim", {"json": {"worker_id": "w", "wait_s": -1}}, {400}),
    ("claim worker id with spaces", "POST", "/jobs/claim", {"json": {"worker_id": "a b; drop table jobs"}}, {400}),
    ("claim worker id huge", "POST", "/jobs/claim", {"json": {"worker_id": "w" * 10_000}}, {400}),
    ("wait ids not a list", "POST", "/evaluations/wait", {"json": {"ids": "{ev}"}}, {400}),
    ("heartbeat no worker", "POST", "/jobs/{job}/heartbeat", {"json": {}}, {400}),
    ("result fitness string", "POST", "/jobs/{job}/result", {"json": {"worker_id": "w-sec-0", "fitness": "1"}}, {400}),
    # ---- NaN / Infinity
    ("NaN in params", "POST", "/runs/{run}/evaluations", raw('{"params": [[NaN, 0, 0]]}'), {400}),
    ("Infinity in params", "POST", "/runs/{run}/evaluations", raw('{"params": [[Infinity, 0, 0]]}'), {400}),
    ("1e999 in params", "POST", "/runs/{run}/evaluations", raw('{"params": [[1e999, 0, 0]]}'), {400}),
    ("NaN option", "POST", "/runs", raw('{"problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},'
                                         ' "algorithm": {"name": "ga", "options": {"sigma": NaN}}}'), {400}),
    ("NaN duration", "POST", "/runs", raw('{"problem": {"kind": "locomotion", "sim": {"duration_s": NaN}}}'), {400}),
    ("Infinity timeout", "POST", "/evaluations/wait", raw('{"ids": ["{ev}"], "timeout_s": Infinity}'), {400}),
    ("NaN wait", "POST", "/jobs/claim", raw('{"worker_id": "w", "wait_s": NaN}'), {400}),
    ("-Infinity fitness", "POST", "/jobs/{job}/result", raw('{"worker_id": "w-sec-0", "fitness": -Infinity}'), {400}),
    ("NaN in query", "GET", "/runs/{run}/evaluations", {"params": {"generation": "NaN"}}, {400}),
    ("inf limit", "GET", "/runs", {"params": {"limit": "inf"}}, {400}),
    # ---- wrong dimension
    ("vector too short", "POST", "/runs/{run}/evaluations", {"json": {"params": [[0.1, 0.2]]}}, {400}),
    ("vector too long", "POST", "/runs/{run}/evaluations", {"json": {"params": [[0.1, 0.2, 0.3, 0.4]]}}, {400}),
    ("mixed lengths", "POST", "/runs/{run}/evaluations", {"json": {"params": [[0, 0, 0], [0, 0]]}}, {400}),
    ("empty vector", "POST", "/runs/{run}/evaluations", {"json": {"params": [[]]}}, {400}),
    ("no vectors", "POST", "/runs/{run}/evaluations", {"json": {"params": []}}, {400}),
    ("flat vector", "POST", "/runs/{run}/evaluations", {"json": {"params": [0.1, 0.2, 0.3]}}, {400}),
    ("strings in vector", "POST", "/runs/{run}/evaluations", {"json": {"params": [["0.1", 0, 0]]}}, {400}),
    ("nested vector", "POST", "/runs/{run}/evaluations", {"json": {"params": [[[0.1], 0, 0]]}}, {400}),
    # ---- huge bodies and lists
    ("30 MB body", "POST", "/runs", raw(b'{"name": "' + b"x" * (30 * MB) + b'"}'), {413}),
    ("9 MB json", "POST", "/runs/{run}/evaluations", raw('{"params": [' + ",".join(["[0.1,0.2,0.3]"] * 700_000) + "]}"), {400, 413}),
    ("too many vectors", "POST", "/runs/{run}/evaluations", {"json": {"params": [[0.0, 0.0, 0.0]] * 10_001}}, {400, 413}),
    ("too many wait ids", "POST", "/evaluations/wait", {"json": {"ids": ["a" * 32] * 10_001}}, {400, 413}),
    ("huge vector", "POST", "/runs/{run}/evaluations", {"json": {"params": [[0.0] * 200_000]}}, {400, 413}),
    ("huge artifact", "PUT", "/runs/{run}/artifacts/big.gif", {"data": b"G" * (21 * MB), "headers": {"Content-Type": "image/gif"}}, {413}),
    ("limit too big", "GET", "/runs", {"params": {"limit": "100000"}}, {400}),
    ("limit zero", "GET", "/runs/{run}/evaluations", {"params": {"limit": "0"}}, {400}),
    ("limit negative", "GET", "/runs", {"params": {"limit": "-5"}}, {400}),
    ("limit text", "GET", "/runs", {"params": {"limit": "ten"}}, {400}),
    ("generation huge query", "GET", "/runs/{run}/evaluations", {"params": {"generation": str(2**80)}}, {400}),
    # ---- things that look like MongoDB operators
    ("$gt worker id", "POST", "/jobs/claim", {"json": {"worker_id": {"$gt": ""}}}, {400}),
    ("$ne run filter", "POST", "/jobs/claim", {"json": {"worker_id": "w", "run_id": {"$ne": None}}}, {400}),
    ("$where run filter", "POST", "/jobs/claim", {"json": {"worker_id": "w", "run_id": "$where"}}, {400}),
    ("$gt wait ids", "POST", "/evaluations/wait", {"json": {"ids": [{"$gt": ""}]}}, {400}),
    ("$where in problem", "POST", "/runs", {"json": {"problem": {"$where": "sleep(1000)"}}}, {400}),
    ("$gt problem kind", "POST", "/runs", {"json": {"problem": {"kind": {"$gt": ""}}}}, {400}),
    ("$set in patch", "PATCH", "/runs/{run}", {"json": {"$set": {"status": "finished"}}}, {400}),
    ("$gt in heartbeat", "POST", "/jobs/{job}/heartbeat", {"json": {"worker_id": {"$gt": ""}}}, {400}),
    ("status[$ne] query", "GET", "/runs", {"params": {"status[$ne]": "x"}}, {400}),
    ("status operator json", "GET", "/runs", {"params": {"status": '{"$gt": ""}'}}, {400}),
    ("generation[$gt] query", "GET", "/runs/{run}/evaluations", {"params": {"generation[$gt]": "0"}}, {400}),
    ("sort $where", "GET", "/runs/{run}/evaluations", {"params": {"sort": "$where"}}, {400}),
    ("sort by params", "GET", "/runs/{run}/evaluations", {"params": {"sort": "params"}}, {400}),
    ("cursor operator", "GET", "/runs", {"params": {"cursor": '{"$where": "sleep(1000)"}'}}, {400}),
    ("cursor forged", "GET", "/runs/{run}/evaluations", {"params": {"cursor": "AAAAAAAAAAAAAAAA"}}, {400}),
    ("export format", "GET", "/runs/{run}/export", {"params": {"format": "pickle"}}, {400}),
    ("legacy $where", "GET", "/get_params", {"params": {"optim_problem": "$where"}, "legacy": True}, {400}),
    ("legacy id operator", "GET", "/get_results", {"params": {"id": '{"$gt": ""}'}, "legacy": True}, {400, 404}),
    # (res=nan is no bad input: an original worker's diverged trial, recorded as a failed
    # trial; tests/server/test_legacy_api.py)
    ("legacy res text", "GET", "/post_results", {"params": {"id": "{ev}", "res": "fast"}, "legacy": True}, {400}),
    ("$where run id", "GET", "/runs/$where", {}, {404}),
    ("operator run id", "GET", "/runs/%7B%22%24gt%22%3A%22%22%7D", {}, {404}),
    # ---- artifact names
    ("artifact ../", "PUT", "/runs/{run}/artifacts/..%2F..%2Fescape.gif", {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {400, 404}),
    ("artifact ../ raw", "GET", "/runs/{run}/artifacts/../../../etc/passwd", {}, {400, 404}),
    ("artifact ..", "PUT", "/runs/{run}/artifacts/..", {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {400, 404, 405}),
    ("artifact backslash", "PUT", "/runs/{run}/artifacts/..%5Cevil.gif", {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {400, 404}),
    ("artifact long name", "PUT", "/runs/{run}/artifacts/" + "a" * 65, {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {400, 404}),
    ("artifact null byte", "PUT", "/runs/{run}/artifacts/a%00.gif", {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {400, 404}),
    ("artifact svg", "PUT", "/runs/{run}/artifacts/x.svg", {"data": b"<svg/>", "headers": {"Content-Type": "image/svg+xml"}}, {400, 415}),
    ("artifact html", "PUT", "/runs/{run}/artifacts/x.html", {"data": b"<script>", "headers": {"Content-Type": "text/html"}}, {400, 415}),
    # ---- unknown ids
    ("unknown run", "GET", "/runs/" + "0" * 32, {}, {404}),
    ("unknown run history", "GET", "/runs/nosuchrun/history", {}, {404}),
    ("unknown run best", "GET", "/runs/nosuchrun/best", {}, {404}),
    ("unknown run export", "GET", "/runs/nosuchrun/export", {}, {404}),
    ("unknown run evaluations", "GET", "/runs/nosuchrun/evaluations", {}, {404}),
    ("post to unknown run", "POST", "/runs/nosuchrun/evaluations", {"json": {"params": [[0, 0, 0]]}}, {404}),
    ("patch unknown run", "PATCH", "/runs/nosuchrun", {"json": {"status": "cancelled"}}, {404}),
    ("unknown evaluation", "GET", "/evaluations/nosuchevaluation", {}, {404}),
    ("wait unknown ids", "POST", "/evaluations/wait", {"json": {"ids": ["nosuchevaluation"], "timeout_s": 0}}, {404}),
    ("heartbeat unknown job", "POST", "/jobs/nosuchjob/heartbeat", {"json": {"worker_id": "w", "lease_token": "t"}}, {404}),
    ("result unknown job", "POST", "/jobs/nosuchjob/result", {"json": {"worker_id": "w", "lease_token": "t", "fitness": 1.0}}, {404}),
    ("artifacts unknown run", "GET", "/runs/nosuchrun/artifacts", {}, {404}),
    ("unknown artifact", "GET", "/runs/{run}/artifacts/nothing.gif", {}, {404}),
    ("put artifact unknown run", "PUT", "/runs/nosuchrun/artifacts/a.gif", {"data": b"GIF89a", "headers": {"Content-Type": "image/gif"}}, {404}),
    ("unicode id", "GET", "/runs/%C3%A9t%C3%A9", {}, {404}),
    ("legacy unknown id", "GET", "/get_results", {"params": {"id": "0" * 24}, "legacy": True}, {404, 400}),
    # ---- other
    ("delete run without its confirmation", "DELETE", "/runs/{run}", {}, {400}),
    ("unknown route", "GET", "/nope", {}, {404}),
    ("unknown query parameter", "GET", "/runs", {"params": {"where": "1=1"}}, {400}),
    ("lease of another worker", "POST", "/jobs/{job}/heartbeat", {"json": {"worker_id": "intruder", "lease_token": "A" * 43}}, {409}),
    ("lease without its secret", "POST", "/jobs/{job}/result", {"json": {"worker_id": "w-sec-0", "fitness": 1e308}}, {400}),
    ("lease with a made-up secret", "POST", "/jobs/{job}/result",
     {"json": {"worker_id": "w-sec-0", "lease_token": "A" * 43, "fitness": 1e308}}, {409}),
]


def substitute(value: Any, ids: dict[str, str]) -> Any:
    if isinstance(value, str):
        for key, ident in ids.items():
            value = value.replace("{" + key + "}", ident)
        return value
    if isinstance(value, bytes):
        for key, ident in ids.items():
            value = value.replace(("{" + key + "}").encode(), ident.encode())
        return value
    if isinstance(value, list):
        return [substitute(v, ids) for v in value]
    if isinstance(value, dict):
        return {k: substitute(v, ids) for k, v in value.items()}
    return value


def snapshot(secured: Any) -> Any:
    """Everything the bad requests must not change."""
    run = secured.api("GET", f"/runs/{secured.run_id}").json()
    evs = secured.api("GET", f"/runs/{secured.run_id}/evaluations").json()["evaluations"]
    runs = [r["id"] for r in secured.api("GET", "/runs").json()["runs"]]
    arts = secured.api("GET", f"/runs/{secured.run_id}/artifacts").json()["artifacts"]
    run.pop("updated_at", None)
    return run, evs, runs, [(a["name"], a["size"]) for a in arts]


@pytest.fixture(scope="module")
def before(secured: Any) -> Any:
    return snapshot(secured)


@pytest.mark.parametrize(("what", "method", "path", "kwargs", "allowed"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_gets_error_json(
    secured: Any, before: Any, token: str, what: str, method: str, path: str, kwargs: dict[str, Any], allowed: set[int]
) -> None:
    ids = {"run": secured.run_id, "ev": secured.evaluation_id, "job": secured.job_id, "done": secured.done_job_id}
    kwargs = substitute(dict(kwargs), ids)
    prefix = "" if kwargs.pop("legacy", False) else "/api/v1"
    headers = kwargs.pop("headers", {})
    resp = secured.raw(method, prefix + substitute(path, ids), headers={**headers, "Authorization": f"Bearer {token}"},
                       **kwargs)
    assert resp.status_code < 500, f"{what}: {resp.status_code} {resp.text[:300]}"
    assert resp.status_code in allowed, f"{what}: {resp.status_code} {resp.text[:300]}"
    assert resp.headers["Content-Type"].startswith("application/json"), resp.headers["Content-Type"]
    body = resp.json()
    assert set(body) == {"error"}, body
    assert isinstance(body["error"]["code"], str) and body["error"]["code"].islower()
    assert isinstance(body["error"]["message"], str) and body["error"]["message"]
    text = resp.text
    assert "Traceback" not in text and 'File "' not in text and "sqlite3." not in text and "pymongo" not in text


def test_nothing_changed(secured: Any, before: Any) -> None:
    """Run last in this module (pytest keeps file order): the bad requests changed nothing."""
    assert snapshot(secured) == before


def test_operator_looking_text_is_stored_as_text(secured: Any) -> None:
    # a run *name* is free text: "$where" is fine, stored and returned literally
    resp = secured.api("POST", "/runs", json={**GOOD_RUN, "name": '{"$where": "sleep(1)"}'})
    assert resp.status_code == 201, resp.text
    run = resp.json()
    assert run["name"] == '{"$where": "sleep(1)"}'
    assert secured.api("GET", f"/runs/{run['id']}").json()["name"] == run["name"]
    secured.api("PATCH", f"/runs/{run['id']}", json={"status": "cancelled"})


def test_case_table_is_sound() -> None:
    names = [c[0] for c in CASES]
    assert len(names) == len(set(names))
    assert all(all(400 <= s < 500 for s in c[4]) for c in CASES)
