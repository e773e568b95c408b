"""Wire models (protocol/wire.py) that more than one package relies on."""

import pytest
from modgait.protocol.wire import ResultItem, TrialOutcome
from pydantic import ValidationError


def test_a_trial_outcome_cannot_be_changed_after_validation():
    """The API hands the validated outcome to the store as it is, so it must stay as validated."""
    outcome = TrialOutcome(fitness=1.0)
    with pytest.raises(ValidationError):
        outcome.fitness = 2.0  # type: ignore[misc]
    item = ResultItem(job_id="j-0", lease_token="secret", error="boom")
    with pytest.raises(ValidationError):
        item.error = None  # type: ignore[misc]
    assert (outcome.fitness, item.error) == (1.0, "boom")
