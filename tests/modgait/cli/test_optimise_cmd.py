"""`modgait optimise` / `resume`: the last lines say how the run ended, and why when every
evaluation failed; a resume of an ended run says so instead of '0 generations'."""

from __future__ import annotations

from click.testing import CliRunner

from modgait.cli import main


def test_resume_of_an_ended_run_says_it_had_ended_and_why_it_failed(failed_run) -> None:
    url, run_id = failed_run
    out = CliRunner().invoke(main, ["resume", run_id, "--server", url, "--no-render", "--quiet"])
    assert out.exit_code == 0, out.output
    assert "0 generations, 0 evaluations" not in out.output
    assert f"run {run_id} was already finished (generation 0, 3 evaluations, best fitness -); nothing left to run" in out.output
    assert "every evaluation failed (3): ZeroDivisionError: division by zero" in out.output
