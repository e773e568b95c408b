from click.testing import CliRunner

from modgait.cli import main


def test_help_lists_the_grid_options():
    result = CliRunner().invoke(main, ["experiment", "--help"])
    assert result.exit_code == 0
    for option in ("--server", "--budget", "--duration", "--seeds", "--push", "--report-only", "--concurrency"):
        assert option in result.output


def test_bad_method_and_seeds_are_usage_errors():
    result = CliRunner().invoke(main, ["experiment", "--methods", "ga,pso", "--report-only"])
    assert result.exit_code == 2 and "pso" in result.output
    result = CliRunner().invoke(main, ["experiment", "--seeds", "x", "--report-only"])
    assert result.exit_code == 2


def test_report_only_on_an_empty_server_lists_every_run_as_missing(server, tmp_path):
    report = tmp_path / "results.md"
    result = CliRunner().invoke(main, ["experiment", "--server", server, "--report-only", "--no-gif",
                                       "--controllers", "cpg", "--methods", "ga,random", "--seeds", "1",
                                       "--budget", "20", "--report", str(report), "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    md = report.read_text()
    assert "Not finished when this report was written (2 runs)" in md
    assert "`cmp-quadruped-cpg-ga-s0-b20-d10-t3`" in md
    assert "modgait experiment --controllers cpg --methods ga,random --seeds 1 --budget 20" in md
