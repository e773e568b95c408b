"""A dataset's history file: optional, validated, and the committed one parses."""

import json
from pathlib import Path

import pytest

from modgait.experiment.history import HISTORY, DatasetHistory, read_history

ROOT = Path(__file__).resolve().parents[3]


def test_a_dataset_without_a_history_reads_as_an_empty_one(tmp_path):
    assert read_history(tmp_path) == DatasetHistory()


def test_a_history_that_does_not_parse_is_an_error_naming_the_file(tmp_path):
    (tmp_path / HISTORY).write_text(json.dumps({"tuning_cut": {"commit": "not a hash", "at": "x"}}))
    with pytest.raises(ValueError, match=HISTORY):
        read_history(tmp_path)
    (tmp_path / HISTORY).write_text(json.dumps({"tunig_cut": {}}))  # a misspelt field is not ignored
    with pytest.raises(ValueError, match="tunig_cut"):
        read_history(tmp_path)


def test_the_committed_history_parses_and_says_when():
    history = read_history(ROOT / "experiments")
    assert history.tuning_cut is not None and history.robot_method_chosen is not None and history.beyond_grid
