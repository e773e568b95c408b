"""A dataset's own history (history.json beside its evaluations): the commits and times the
report cites for that data (when the tuning pass lost a seed, when the other bodies' method
was fixed) and its pointers to studies made beyond the grid. It belongs to one dataset, so it
lives with that data, not in the report's code; a dataset without the file reports without
those sentences."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

HISTORY = "history.json"


class Milestone(BaseModel):
    """A change in the code the data was made with: its commit and when it was made."""

    model_config = ConfigDict(extra="forbid")
    commit: str = Field(pattern=r"^[0-9a-f]{7,40}$")
    at: str = Field(description="ISO 8601 time the change was made (git log author date)")
    note: str = ""


class DatasetHistory(BaseModel):
    """Everything optional: each field adds its sentence to the report when present."""

    model_config = ConfigDict(extra="forbid")
    tuning_cut: Milestone | None = Field(None, description="when the tuning pass's seeds were cut while it ran")
    robot_method_chosen: Milestone | None = Field(None, description="when GridConfig.robot_method was fixed")
    beyond_grid: str = Field("", description="the report's pointer to searches beyond the grid (its last sentence)")
    earlier_data: str = Field("", description="what earlier sessions left beside this data and why the report does "
                              "not use it (after the run list's first sentence)")
    coupling_single_trials: str = Field("", description="single trials of this data's vectors with and without the "
                                        "CPG coupling, measured once; quoted after the coupling check")
    notes: dict[str, str] = Field(default_factory=dict, description="for readers of the file only; the report "
                                  "does not read them")


def read_history(directory: Path) -> DatasetHistory:
    """The history committed in `directory`, or an empty one when there is none; a file that
    does not parse is an error naming the file (never silently ignored)."""
    path = directory / HISTORY
    if not path.exists():
        return DatasetHistory()
    raw: Any = json.loads(path.read_text(encoding="utf-8"))
    try:
        return DatasetHistory.model_validate(raw)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
