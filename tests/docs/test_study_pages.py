"""docs/ keeps one short page per study; its figures are copied from the study's own page
under experiments/ (generated, or the notebook that the study's summary command prints),
so every decimal figure of the short page must appear there: a figure that changes in the
data and not in docs/ fails here instead of going stale."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STUDIES = {
    "docs/results.md": ["experiments/results.md", "experiments/fast-gaits.md"],
    "docs/fast-gaits.md": ["experiments/fast-gaits.md"],
}
# figures that are facts of the setup, not results: the motor's limits, the body's length
SETUP = {"1.5", "0.5", "1.0"}
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:,\d{3})*\.\d+")


def figures(text: str) -> set[str]:
    """The decimal figures of a page's prose and tables, each as written (outside code)."""
    body = re.sub(r"```.*?```", "", text, flags=re.S)  # commands are not figures
    return {m.group(0) for m in NUMBER.finditer(body)} - SETUP


@pytest.mark.parametrize("page", sorted(STUDIES))
def test_every_figure_of_a_short_page_is_its_studys(page: str) -> None:
    sources = set().union(*(figures((ROOT / s).read_text()) for s in STUDIES[page]))
    missing = sorted(figures((ROOT / page).read_text()) - sources)
    assert not missing, f"{page} quotes figures its study's page does not have: {missing}"


@pytest.mark.parametrize("page", sorted(STUDIES))
def test_a_short_page_is_short(page: str) -> None:
    lines = (ROOT / page).read_text().splitlines()
    assert len(lines) <= 150, f"{page}: {len(lines)} lines"


def test_no_docs_prose_line_over_200_characters() -> None:
    long = []
    for path in sorted((ROOT / "docs").glob("*.md")):
        in_code = False
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if line.startswith("```"):
                in_code = not in_code
            elif not in_code and not line.startswith("|") and len(line) > 200:
                long.append(f"{path.relative_to(ROOT)}:{number} ({len(line)})")
    assert not long, long


def test_the_checker_finds_a_figure_not_in_the_source() -> None:
    assert figures("held out 10.00 m (9.34-10.67), 1,440.5 of them; `x 2.5`\n```\nrun 3.7\n```") == {
        "10.00", "9.34", "10.67", "1,440.5", "2.5"}
