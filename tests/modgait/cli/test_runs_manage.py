"""`modgait runs tag|note|archive|unarchive|delete|importance` and `runs list --tag/--archived`
against a live server."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from modgait.cli import main

BENCH = {"kind": "benchmark", "function": "sphere", "dimension": 3}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):
    from modgait.server.embedded import live_server

    tmp = tmp_path_factory.mktemp("manage")
    with live_server(f"sqlite:///{tmp}/modgait.db") as url:
        yield url


@pytest.fixture
def client(server):
    from modgait.protocol.client import ApiClient

    with ApiClient(server) as c:
        yield c


def _cli(server, *args, input=None):
    out = CliRunner().invoke(main, ["runs", *args, "--server", server], input=input)
    return out


def _listed(server, *args):
    out = CliRunner().invoke(main, ["runs", "--server", server, "--json", *args])
    assert out.exit_code == 0, out.output
    return [json.loads(line)["id"] for line in out.output.splitlines()]


def test_tag_remove_note_and_list_by_tag(server, client):
    run = client.create_run({"name": "tagged", "problem": BENCH, "algorithm": {"name": "random"}})
    out = _cli(server, "tag", run["id"], "sweep", "baseline")
    assert out.exit_code == 0, out.output
    assert out.output.strip() == f"run {run['id']} tags: baseline sweep"
    assert _cli(server, "tag", run["id"], "sweep", "--remove").output.strip() == f"run {run['id']} tags: baseline"
    assert _cli(server, "note", run["id"], "reference gait").exit_code == 0
    assert _listed(server, "--tag", "baseline") == [run["id"]]
    out = CliRunner().invoke(main, ["runs", "list", "--tag", "baseline", "--server", server])
    (row,) = [line for line in out.output.splitlines() if line.startswith(run["id"])]
    assert row.endswith("baseline")
    show = _cli(server, "show", run["id"]).output
    assert "  tags        baseline" in show and "  note        reference gait" in show
    assert _cli(server, "note", run["id"], "").output.strip() == f"run {run['id']} note: (none)"


def test_a_bad_tag_is_a_clear_error(server, client):
    run = client.create_run({"problem": BENCH, "algorithm": {"name": "random"}})
    out = _cli(server, "tag", run["id"], "has space")
    assert out.exit_code == 1 and "Traceback" not in out.output
    assert "tags.0" in out.output and "HTTP 400 invalid_body" in out.output


def test_archive_hides_until_unarchived(server, client):
    run = client.create_run({"problem": BENCH, "algorithm": {"name": "random"}})
    assert _cli(server, "archive", run["id"]).output.strip() == f"run {run['id']} is archived"
    assert run["id"] not in _listed(server)
    assert run["id"] in _listed(server, "--archived")
    assert _cli(server, "unarchive", run["id"]).exit_code == 0
    assert run["id"] in _listed(server)


def test_delete_asks_first_and_refuses_an_open_run(server, client):
    run = client.create_run({"name": "doomed", "problem": BENCH, "algorithm": {"name": "random"}})
    out = _cli(server, "delete", run["id"], "--yes")
    assert out.exit_code == 1 and "cancel it first" in out.output and "409 run_open" in out.output
    client.patch_run(run["id"], status="cancelled")
    out = _cli(server, "delete", run["id"], input="n\n")
    assert out.exit_code == 1 and "Delete run" in out.output and "Aborted" in out.output
    assert client.get_run(run["id"])["id"] == run["id"]  # said no: still there
    out = _cli(server, "delete", run["id"], input="y\n")
    assert out.exit_code == 0 and out.output.strip().endswith(f"deleted run {run['id']}")
    assert run["id"] not in _listed(server, "--archived")


def test_importance_with_too_few_evaluations_says_so(server, client):
    run = client.create_run({"problem": BENCH, "algorithm": {"name": "random"}, "seed": 3})
    out = _cli(server, "importance", run["id"])
    assert out.exit_code == 1 and "Traceback" not in out.output
    assert "parameter importance needs at least 20" in out.output and "409 too_few_evaluations" in out.output


def test_importance_prints_names_and_units_most_important_first(server, client, monkeypatch):
    """The table of the server's answer (the computation itself: tests/server/test_run_labels_api.py)."""
    from modgait.protocol.client import ApiClient

    answer = {"method": "fanova", "evaluations": 30, "done": 31, "seed": 3, "parameters": [
        {"name": "amplitude.core/left#0", "unit": "rad", "index": 1, "importance": 0.75},
        {"name": "frequency", "unit": "Hz", "index": 0, "importance": 0.25}]}  # fmt: skip
    monkeypatch.setattr(ApiClient, "importance", lambda self, run_id: answer)
    out = _cli(server, "importance", "some-run")
    assert out.exit_code == 0, out.output
    header, first, second = out.output.splitlines()
    assert header == "parameter importance of run some-run (fanova, 30 of 31 done evaluations, seed 3)"
    assert first.split()[:3] == ["amplitude.core/left#0", "(rad)", "75.0%"] and first.count("#") == 1 + 22
    assert second.split()[:3] == ["frequency", "(Hz)", "25.0%"] and second.endswith("#" * 8)
