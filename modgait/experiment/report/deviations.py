"""The section "Deviations from the report's models and methods" (modgait.experiment.quotes)."""

from __future__ import annotations

from modgait.experiment.quotes import DEVIATIONS


def deviations() -> list[str]:
    rows = ["| topic | the report says (chapter: words) | modgait does | why |", "|---|---|---|---|"]
    rows += [f"| {d['topic']} | {d['report']} | {d['ours']} | {d['why']} |" for d in DEVIATIONS]
    return ["## Deviations from the report's models and methods", "",
            "Every difference we know of, in one table. Quotes are the report's words "
            "(*Learning walking skills for modular robots*, chapters 3-5).", "", *rows, ""]
