"""experiments/results.md, written from the committed data alone (modgait.experiment.dataset): the
grid's status, the main table, every verdict with its test, the headline run, the tuning pass
and the deviations from the report. One module per section of the document; `render` places
them in order, `data` is what they all read (ReportData and its small helpers)."""

from modgait.experiment.report.render import render_markdown, write_report
from modgait.experiment.report.reproduce import AUDIT_COMMAND, REPLAY_COMMAND, REPORT_COMMAND

__all__ = ["AUDIT_COMMAND", "REPLAY_COMMAND", "REPORT_COMMAND", "render_markdown", "write_report"]
