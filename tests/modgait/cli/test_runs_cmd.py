"""`modgait runs show`: a run's parameters under their names, and why its evaluations failed."""

from __future__ import annotations

from click.testing import CliRunner

from modgait.cli import main


def test_show_says_why_every_evaluation_failed(failed_run) -> None:
    url, run_id = failed_run
    out = CliRunner().invoke(main, ["runs", "show", run_id, "--server", url])
    assert out.exit_code == 0, out.output
    lines = out.output.splitlines()
    (first,) = [line for line in lines if line.startswith("  failures")]
    assert "every evaluation failed (3): ZeroDivisionError: division by zero (5 trials of 3 evaluations" in first
    assert any("also: RuntimeError: boom (1 trials of 1 evaluations" in line for line in lines)
    assert "no evaluation succeeded: see failures" in out.output


def test_show_names_the_best_parameters(failed_run) -> None:
    from modgait.protocol.client import ApiClient

    url, _ = failed_run
    client = ApiClient(url)
    run = client.create_run({"problem": {"kind": "locomotion", "robot": {"preset": "quadruped"},
                                         "controller": {"type": "cpg"}}, "trials": 1})
    client.post_evaluations(run["id"], 0, "g0", [[0.25] * 12])
    (job,) = client.claim_jobs("cli-host-1-0", 10, wait_s=0, run_id=run["id"])["jobs"]
    client.post_result(job["job_id"], {"worker_id": "cli-host-1-0", "fitness": 1.5})
    out = CliRunner().invoke(main, ["runs", "show", run["id"], "--server", url])
    assert out.exit_code == 0, out.output
    assert "failures" not in out.output
    rows = [line.split() for line in out.output.splitlines() if line.startswith("    ")]
    assert rows[0] == ["frequency", "+0.2500", "Hz"]
    assert rows[1] == ["amplitude.core/left/right#0", "+0.2500", "rad"]
    assert [r[0] for r in rows] == [p["name"] for p in run["parameters"]]


def test_the_list_marks_a_run_whose_every_evaluation_failed(failed_run) -> None:
    url, run_id = failed_run
    out = CliRunner().invoke(main, ["runs", "--server", url])
    assert out.exit_code == 0, out.output
    (row,) = [line for line in out.output.splitlines() if line.startswith(run_id)]
    assert "- (all failed)" in row
