"""modgait.cli.problem_options: the help shows the problem's real defaults, read from the
models (it had said 1-2.5 Hz and 1 Hz for the CPG's range and the base frequency)."""

from __future__ import annotations

import click
from click.testing import CliRunner

from modgait.cli.problem_options import problem_from_options, problem_options


@click.command()
@problem_options
def show(**kw: object) -> None:
    click.echo("ok")


def test_help_shows_the_models_defaults() -> None:
    text = " ".join(CliRunner().invoke(show, ["--help"], terminal_width=400).output.split())
    assert "--cpg-freq-min-hz FLOAT RANGE cpg: frequency at parameter -1 (Hz) [1.5]" in text
    assert "--fourier-frequency-hz FLOAT RANGE fourier: base frequency f [1.5]" in text
    assert "--lsm-frequency-hz FLOAT RANGE lsm: target oscillation frequency [2]" in text
    assert "[envelope]" in text and "[envelope|position|pid]" in text
    assert "2: all of it) [2; absent from a stored problem: 1]" in text
    assert "Physics timestep in seconds [1/240]" in text


def test_offset_span_and_servo_reach_the_problem() -> None:
    problem = problem_from_options(controller="cpg", controller__cpg__offset_span=1.5, servo="position")
    assert problem["controller"]["offset_span"] == 1.5 and problem["sim"]["servo"] == "position"
    new = problem_from_options(controller="cpg")
    assert new["controller"]["offset_span"] == 2.0 and new["sim"]["servo"] == "envelope"


def test_a_whole_problem_is_taken_as_given_like_a_stored_one() -> None:
    stored = '{"kind": "locomotion", "robot": {"preset": "quadruped"}, "controller": {"type": "cpg"}}'
    problem = problem_from_options(problem=stored)
    assert problem["sim"]["servo"] == "position" and problem["controller"]["offset_span"] == 1.0


def test_problem_flags_beside_a_whole_problem_are_refused_not_ignored():
    from click.testing import CliRunner

    from modgait.cli import main

    whole = '{"kind": "benchmark", "function": "sphere", "dimension": 2}'
    out = CliRunner().invoke(main, ["simulate", "--problem", whole, "--servo", "envelope", "--params", "zeros"])
    assert out.exit_code == 2 and "--servo would be ignored" in out.output
    assert CliRunner().invoke(main, ["simulate", "--problem", whole, "--params", "zeros"]).exit_code == 0
