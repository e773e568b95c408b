"""`modgait runs export` (modgait/results.py) and `ApiClient.dataframe`: a run's results
written as CSV, JSON lines and Parquet read back equal to what the server stored."""

from __future__ import annotations

import csv
import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from modgait.protocol import tables
from modgait.protocol.client import ApiClient, MissingExtra
from modgait.server.embedded import live_server

from modgait.cli import main

WORKER = "export-host-1-0"


def _metrics(index: int, trial: int) -> dict[str, Any]:
    return {
        "distance": 0.5 + index / 7 + trial / 3,  # floats that CSV must keep exactly
        "displacement": [0.1 * index, -0.2 * trial],
        "energy_j": 10 + index,
        "flipped": trial == 1,
        "unphysical": None if index % 2 else "exploded",
        "path": [[t / 10, 0.01 * t, 0.0] for t in range(30)],
    }


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A locomotion run of 2 generations x 3 evaluations x 2 trials: results with metrics,
    one trial failed for good (an error, no fitness) so one evaluation is failed."""
    tmp = tmp_path_factory.mktemp("export")
    with live_server(f"sqlite:///{tmp}/modgait.db", config={"MAX_ATTEMPTS": 1}) as url:
        client = ApiClient(url)
        spec = {
            "name": "export-me",
            "problem": {"kind": "locomotion", "robot": {"preset": "quadruped"},
                        "controller": {"type": "cpg"}},
            "algorithm": {"name": "random", "options": {}},
            "budget": {"max_evaluations": 6},
            "trials": 2,
            "seed": 11,
        }
        created = client.create_run(spec)
        dim = created["dimension"]
        for g in range(2):
            params = [[math.sin(1.1 * i + 0.3 * j + g) for j in range(dim)] for i in range(3)]
            client.post_evaluations(created["id"], g, f"g{g}", params)
            while jobs := client.claim_jobs(WORKER, 10, wait_s=0, run_id=created["id"])["jobs"]:
                for job in jobs:
                    ev = client.get_evaluation(job["evaluation_id"])
                    if ev["index"] == 4 and job["trial"] == 1:
                        body = {"worker_id": WORKER, "error": "simulation exploded"}
                    else:
                        m = _metrics(ev["index"], job["trial"])
                        body = {"worker_id": WORKER, "fitness": m["distance"], "metrics": m,
                                "wall_time_s": 0.25}
                    client.post_result(job["job_id"], {**body, "lease_token": job["lease_token"]})
        client.patch_run(created["id"], status="finished")
        stored = [client.get_evaluation(e["id"]) for e in client.iter_evaluations(created["id"])]
        yield {"url": url, "id": created["id"], "stored": stored, "dimension": dim, "doc": client.get_run(created["id"])}
        client.close()


def _export(run: dict[str, Any], tmp_path: Path, fmt: str, *extra: str) -> Path:
    out = tmp_path / f"out.{fmt}"
    result = CliRunner().invoke(
        main, ["runs", "export", run["id"], "--server", run["url"], "--format", fmt, "--out", str(out), *extra]
    )
    assert result.exit_code == 0, result.output
    return out


def _expected(run: dict[str, Any]) -> tuple[list[dict[str, Any]], list[str]]:
    columns, rows = tables.run_table(run["doc"], run["stored"], "trial")
    return rows, columns


def test_the_run_has_what_the_export_must_carry(run: dict[str, Any]) -> None:
    rows, columns = _expected(run)
    assert len(rows) == 12
    assert {"m_distance", "m_displacement_0", "m_displacement_1", "m_flipped", "m_unphysical"} <= set(columns)
    assert not [c for c in columns if c.startswith("m_path")], "the ground track is not table data"
    # the CPG's parameters under their names (the robot's joints), after every other column
    assert columns[-run["dimension"]:][:2] == ["frequency", "amplitude.core/left/right#0"]
    assert "lag.core/right/right#0" in columns and "p0" not in columns
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["error"] == "simulation exploded"
    assert failed[0]["evaluation_status"] == "failed" and failed[0]["fitness"] is None


def test_jsonl_round_trip(run: dict[str, Any], tmp_path: Path) -> None:
    rows, columns = _expected(run)
    lines = _export(run, tmp_path, "jsonl").read_text().splitlines()
    back = [json.loads(line) for line in lines]
    assert back == [{c: row.get(c) for c in columns} for row in rows]
    assert all(list(b) == columns for b in back)


def test_csv_round_trip(run: dict[str, Any], tmp_path: Path) -> None:
    rows, columns = _expected(run)
    with _export(run, tmp_path, "csv").open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        back = list(reader)
    assert header == columns
    assert len(back) == len(rows)
    for row, cells in zip(rows, back, strict=True):
        for column, cell in zip(columns, cells, strict=True):
            assert cell == _csv_text(row.get(column)), (column, cell, row.get(column))
            value = row.get(column)
            if isinstance(value, float):
                assert float(cell) == value, "floats are written exactly"


def _csv_text(value: Any) -> str:
    return "" if value is None else str(value)


def test_parquet_round_trip(run: dict[str, Any], tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is in the data extra")
    rows, columns = _expected(run)
    table = pq.read_table(_export(run, tmp_path, "parquet"))
    assert table.column_names == columns
    assert table.to_pylist() == [{c: row.get(c) for c in columns} for row in rows]


def test_three_formats_read_back_equal_in_pandas(run: dict[str, Any], tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas", reason="pandas is in the data extra")
    pytest.importorskip("pyarrow", reason="pyarrow is in the data extra")
    frames = {
        "csv": pd.read_csv(_export(run, tmp_path, "csv")),
        "jsonl": pd.read_json(_export(run, tmp_path, "jsonl"), lines=True, dtype=False, precise_float=True),
        "parquet": pd.read_parquet(_export(run, tmp_path, "parquet")),
        "client": ApiClient(run["url"]).dataframe(run["id"], per="trial"),
    }
    reference = _normalised(frames.pop("client"))
    assert len(reference) == 12
    for fmt, frame in frames.items():
        back = _normalised(frame)
        for a, b in zip(back, reference, strict=True):
            diff = {k: (a.get(k), b.get(k)) for k in set(a) | set(b) if a.get(k) != b.get(k)}
            assert not diff, (fmt, diff)


def _normalised(frame: Any) -> list[dict[str, Any]]:
    """Rows with missing values as None and numbers as floats, so the formats' own type
    choices (CSV has no types; a column with gaps is float in pandas) compare equal."""
    out = []
    for record in frame.to_dict(orient="records"):
        row = {}
        for key, value in record.items():
            if value is None or (isinstance(value, float) and math.isnan(value)):
                value = None
            elif isinstance(value, bool) or type(value).__name__ == "bool_":
                value = bool(value)
            elif isinstance(value, int | float) or hasattr(value, "item"):
                value = float(value)
            row[key] = value
        out.append(row)
    return out


def test_per_evaluation_export_and_dataframe(run: dict[str, Any], tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas", reason="pandas is in the data extra")
    out = _export(run, tmp_path, "csv", "--per", "evaluation")
    back = pd.read_csv(out)
    frame = ApiClient(run["url"]).dataframe(run["id"])
    names = [p["name"] for p in run["doc"]["parameters"]]
    assert list(back.columns) == list(frame.columns) == tables.evaluation_columns(2, names)
    assert list(frame.columns)[:2] == ["run_id", "evaluation_id"] and (frame["run_id"] == run["id"]).all()
    assert _normalised(back) == _normalised(frame)
    assert len(frame) == 6
    fitness = {e["id"]: e["fitness"] for e in run["stored"]}
    for _, row in frame.iterrows():
        stored = fitness[row["evaluation_id"]]
        assert (stored is None and math.isnan(row["fitness"])) or row["fitness"] == stored


def test_stdout_and_bad_choices(run: dict[str, Any]) -> None:
    runner = CliRunner()
    result = runner.invoke(main, ["runs", "export", run["id"], "--server", run["url"], "--format", "jsonl", "--out", "-"])
    assert result.exit_code == 0, result.output
    assert len([line for line in result.output.splitlines() if line.startswith("{")]) == 12
    result = runner.invoke(main, ["runs", "export", "nope", "--server", run["url"], "--format", "bogus"])
    assert result.exit_code == 2 and "bogus" in result.output
    result = runner.invoke(main, ["runs", "export", "nope", "--server", run["url"], "--out", "-"])
    assert result.exit_code == 1 and "Traceback" not in result.output


def test_export_follows_standard_output(run: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`modgait runs export RUN > file` writes the table to the redirect (the issue's empty
    file); on a terminal it goes to the default file and says so before downloading."""
    from modgait.cli import runs_cmd

    monkeypatch.chdir(tmp_path)
    rows, columns = _expected(run)
    piped = CliRunner().invoke(main, ["runs", "export", run["id"], "--server", run["url"]])  # stdout is no tty
    assert piped.exit_code == 0, piped.output
    assert piped.stdout.splitlines()[0] == ",".join(columns) and len(piped.stdout.splitlines()) == len(rows) + 1
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(runs_cmd, "_stdout_is_terminal", lambda: True)
    shown = CliRunner().invoke(main, ["runs", "export", run["id"], "--server", run["url"]])
    assert shown.exit_code == 0, shown.output
    default = f"run-{run['id']}-trials.csv"
    assert shown.stderr.splitlines()[0] == f"writing {default} (standard output is a terminal; --out - prints the table)"
    assert (tmp_path / default).read_text().splitlines()[0] == ",".join(columns)
    refused = CliRunner().invoke(main, ["runs", "export", run["id"], "--server", run["url"], "--format", "parquet", "--out", "-"])
    assert refused.exit_code == 2 and "parquet is binary" in refused.output


def test_parquet_to_a_redirected_standard_output(run: dict[str, Any]) -> None:
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is in the data extra")
    import pyarrow as pa

    out = CliRunner().invoke(main, ["runs", "export", run["id"], "--server", run["url"], "--format", "parquet"])
    assert out.exit_code == 0, out.output
    table = pq.read_table(pa.BufferReader(out.stdout_bytes))
    assert table.column_names == _expected(run)[1]


def test_missing_pandas_or_pyarrow_is_a_clear_error(
    run: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(MissingExtra, match=r"modgait\[data\]"):
        ApiClient(run["url"]).dataframe(run["id"])
    result = CliRunner().invoke(
        main, ["runs", "export", run["id"], "--server", run["url"], "--format", "parquet",
               "--out", str(tmp_path / "x.parquet")]
    )
    assert result.exit_code == 1
    assert "pyarrow is not installed" in result.output and "modgait[data]" in result.output
    # CSV and JSON lines need neither
    assert _export(run, tmp_path, "csv").stat().st_size > 0
