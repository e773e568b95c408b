from click.testing import CliRunner

from modgait.cli import main


def test_help_lists_the_subcommands_and_their_options():
    result = CliRunner().invoke(main, ["experiment", "--help"])
    assert result.exit_code == 0
    for sub in ("run", "export", "report"):
        assert sub in result.output
    result = CliRunner().invoke(main, ["experiment", "run", "--help"])
    for option in ("--server", "--seeds", "--duration", "--tuning", "--concurrency", "--methods"):
        assert option in result.output
    result = CliRunner().invoke(main, ["experiment", "report", "--help"])
    assert "--from" in result.output and "--out" in result.output


def test_bad_method_and_seeds_are_usage_errors(tmp_path):
    result = CliRunner().invoke(main, ["experiment", "report", "--from", str(tmp_path), "--methods", "ga,pso"])
    assert result.exit_code == 2 and "pso" in result.output
    result = CliRunner().invoke(main, ["experiment", "run", "--seeds", "x"])
    assert result.exit_code == 2


def test_report_on_empty_data_lists_every_planned_cell_as_still_to_run(tmp_path):
    out = tmp_path / "results.md"
    result = CliRunner().invoke(main, ["experiment", "report", "--from", str(tmp_path), "--out", str(out),
                                       "--controllers", "cpg", "--methods", "ga-report,random", "--seeds", "5",
                                       "--duration", "20", "--no-plots"])
    assert result.exit_code == 0, result.output
    md = out.read_text()
    assert "**The grid is not complete.**" in md
    assert "| cpg | ga-report | 720 | 0 (—) | 5 | — |" in md and "| cpg | random | 720 | 0 (—) | 5 | — |" in md
    assert "| cpg | ga-report (40gen) | 984 | 0 (—) | 1 | — |" in md
    assert (tmp_path / "tuning-pass.json").exists()
