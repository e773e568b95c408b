"""The dashboard's copies of the wire's limits (it checks a tag before sending it, and asks for
importance only once the server would compute it) are the wire's."""

from __future__ import annotations

import re
from pathlib import Path

from modgait.protocol import wire


def _read(name: str) -> str:
    import modgait.server.dashboard as dashboard

    return (Path(dashboard.__file__).parent / "static" / "js" / name).read_text()


def test_the_dashboards_tag_rule_and_limits_are_the_wires() -> None:
    labels = _read("pages/labels.js")
    assert f"const TAG = /{wire.TAG_PATTERN}/;" in labels
    assert re.search(rf"const MAX_NOTE = {wire.MAX_NOTE_CHARS};", labels)
    run = _read("pages/run.js")
    assert f"const MIN_IMPORTANCE = {wire.MIN_IMPORTANCE_EVALUATIONS};" in run
    assert f"const ANALYSIS_N = {wire.MAX_IMPORTANCE_EVALUATIONS};" in run
