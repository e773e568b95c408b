"""modgait.notebook.optimise: a whole run on an embedded server with local worker processes,
its per-evaluation table, held-out validation, and everything stopped at the end or on an
interrupt."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import requests
from modgait.protocol.client import ApiClient, ApiError, MissingExtra

from modgait import local_workers, notebook

SPHERE = {"kind": "benchmark", "function": "sphere", "dimension": 3}


def _sphere(tmp_path: Path, folder: str, **kw: Any) -> notebook.Result:
    kw.setdefault("progress", False)
    return notebook.optimise(SPHERE, algorithm="cma-es", budget=14, trials=2, seed=11, procs=1,
                             data_dir=tmp_path / folder, **kw)


def _recording(started: list[Any]) -> Any:
    """``start_workers`` that appends (url, process) to `started`."""
    real = local_workers.start_workers

    def start(url: str, *args: Any, **kw: Any) -> Any:
        started.append((url, real(url, *args, **kw)))
        return started[-1][1]

    return start


@pytest.fixture(scope="module")
def kept(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[notebook.Result, list[Any]]]:
    """One validated sphere run whose server is kept, and the progress reports it sent."""
    reports: list[Any] = []
    started: list[Any] = []
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(local_workers, "start_workers", _recording(started))
        result = _sphere(tmp_path_factory.mktemp("kept"), "a", keep=True, validate=4, progress=reports.append)
    (_, workers), = started
    assert workers.poll() is not None  # kept: the server, not the workers
    with result:
        yield result, reports
    assert result.url is None  # closed with the block


def test_the_table_is_the_runs_evaluations(kept: tuple[notebook.Result, list[Any]]) -> None:
    result, reports = kept
    assert result.status == "finished" and result.url is not None
    with ApiClient(result.url) as client:
        stored = list(client.iter_evaluations(result.run_id, fields="summary"))
        assert result.dataframe().equals(client.dataframe(result.run_id))
    table = result.dataframe()
    assert sorted(table["evaluation_id"]) == sorted(e["id"] for e in stored)
    assert len(table) == result.evaluations == 14
    assert table["fitness"].max() == result.best
    assert [r.generation for r in reports] == list(range(len(reports))) and len(reports) == result.generations
    assert list(result.best_params) == ["p0", "p1", "p2"]
    assert (result.data_dir / "modgait.db").exists() and result.store_url.endswith("modgait.db")


def test_validate_gives_the_held_out_trials(kept: tuple[notebook.Result, list[Any]]) -> None:
    result, _ = kept
    assert result.validation is not None and result.validation["status"] == "done"
    assert len(result.held_out) == 4 and set(result.held_out["run_id"]) == {result.run_id}


def test_the_same_seed_gives_the_same_best(kept: tuple[notebook.Result, list[Any]], tmp_path: Path) -> None:
    first, _ = kept
    second = _sphere(tmp_path, "b")
    assert second.run_id != first.run_id and second.url is None and second.held_out is None
    assert (second.seed, second.best, second.best_params) == (first.seed, first.best, first.best_params)
    assert second.dataframe()["fitness"].tolist() == first.dataframe()["fitness"].tolist()


def test_a_short_locomotion_run(tmp_path: Path) -> None:
    result = notebook.optimise(robot="quadruped", controller="cpg", duration=0.5, algorithm="random", budget=6,
                               trials=1, seed=3, procs=1, data_dir=tmp_path, progress=False)
    table = result.dataframe()
    assert result.status == "finished" and len(table) == result.evaluations == 6
    assert "frequency" in result.best_params and "frequency" in table.columns  # named parameters
    assert table["fitness"].max() == result.best


def test_an_interrupt_stops_the_workers_and_the_server(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                       caplog: pytest.LogCaptureFixture) -> None:
    started: list[Any] = []

    def interrupt(report: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(local_workers, "start_workers", _recording(started))
    try:
        _sphere(tmp_path, "i", progress=interrupt)
    except KeyboardInterrupt as interrupted:
        # checked while the exception (and so optimise's frame) is alive: its stop, not the
        # garbage collector closing a forgotten context, is what must have stopped the server
        assert interrupted.__traceback__ is not None
        (url, workers), = started
        assert workers.poll() is not None
        with pytest.raises(requests.ConnectionError):
            requests.get(f"{url}/api/v1/health", timeout=2)
        (warning,) = [r for r in caplog.records if r.name == "modgait.notebook"]
        assert "interrupted" in warning.getMessage() and "modgait resume" in warning.getMessage()
    else:
        pytest.fail("the interrupt was not raised again")


def test_a_missing_extra_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pandas" else real(name, *a))
    with pytest.raises(MissingExtra, match=r"pip install 'modgait\[data\]'"):
        notebook.optimise(SPHERE, budget=4)


def test_held_out_trials_must_be_whole_evaluations() -> None:
    with pytest.raises(ValueError, match="whole evaluations of 3 trials"):
        notebook.optimise(SPHERE, budget=4, trials=3, validate=4)


def test_bad_input_is_refused_before_a_run_starts(tmp_path: Path) -> None:
    with pytest.raises(ApiError) as refused:
        notebook.optimise(SPHERE, budget=4, trials=0, procs=1, data_dir=tmp_path, progress=False)
    assert refused.value.status == 400 and "trials" in str(refused.value)
