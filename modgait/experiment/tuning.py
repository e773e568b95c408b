"""The tuning pass's summary and its one rule for picking the winner.

Every controller gets the same procedure (modgait.experiment.grid: four candidates of its
frequency / range and scale parameter, random search, TUNING_SEEDS, one budget). The
rule: **the candidate with the highest mean held-out score over the tuning seeds wins**
(held-out = the run's best vector re-evaluated on trial seeds no run used; the final best
is the luckiest of many noisy evaluations). A candidate without a held-out score for
every tuning seed cannot win. Ties (equal means to 1e-9) go to the earlier candidate.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from modgait.experiment.dataset import Run

RULE = ("the candidate with the highest mean held-out score over the tuning seeds wins; a candidate "
        "needs a held-out score on every tuning seed")


def summarise(runs: Sequence[Run], seeds: Sequence[int]) -> dict[str, Any]:
    """{"rule", "seeds", "controllers": {controller: {"winner", "settings", "candidates": [...]}}}."""
    out: dict[str, Any] = {"rule": RULE, "seeds": list(seeds), "controllers": {}}
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        if run.kind == "tuning" and run.finished and run.seed in seeds:  # other seeds are not the procedure
            groups.setdefault((run.controller, run.tag), []).append(run)
    for (controller, tag), members in groups.items():
        members.sort(key=lambda r: r.seed)
        held = [r.held_out_mean for r in members if r.held_out_mean is not None]
        finals = [r.best for r in members if r.best is not None]
        entry = out["controllers"].setdefault(controller, {"winner": None, "settings": None, "candidates": []})
        entry["candidates"].append({
            "tag": tag, "settings": members[0].settings, "seeds": [r.seed for r in members],
            "budget": members[0].budget, "method": members[0].method,
            "duration_s": members[0].problem.get("sim", {}).get("duration_s"),
            "final_best": finals, "held_out": held,
            "held_out_mean": statistics.fmean(held) if held else None,
            "complete": sorted(r.seed for r in members if r.held_out_mean is not None) == sorted(seeds),
        })
    from modgait.experiment.grid import TUNING_CANDIDATES

    for controller, entry in out["controllers"].items():
        order = list(TUNING_CANDIDATES.get(controller, {}))
        entry["candidates"].sort(key=lambda c: order.index(c["tag"]) if c["tag"] in order else len(order))
        eligible = [c for c in entry["candidates"] if c["complete"]]
        if eligible:
            best = eligible[0]
            for c in eligible[1:]:
                if c["held_out_mean"] > best["held_out_mean"] + 1e-9:
                    best = c
            entry["winner"], entry["settings"] = best["tag"], best["settings"]
    return out
