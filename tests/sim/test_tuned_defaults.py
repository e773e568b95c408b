"""The controller defaults are the tuning pass's winners (experiments/results.md, Tuning pass;
docs/sim.md). Changing a default changes what every stored-by-default parameter vector
means and the problem of every comparison cell, so the values are pinned here, and
checked against the committed tuning summary they came from."""

import json
from pathlib import Path

import pytest
from modgait.sim.controllers.spec import CPGSpec, FourierSpec, LSMSpec

ROOT = Path(__file__).resolve().parents[2]
TUNED = {
    "cpg": {
        "freq_max_hz": 3.0,
        "freq_min_hz": 1.5
    },
    "fourier": {
        "frequency_hz": 1.5
    },
    "lsm": {
        "frequency_hz": 2.0,
        "weight_scale": 2.0
    }
}
SPECS = {"cpg": CPGSpec(type="cpg"), "fourier": FourierSpec(type="fourier"), "lsm": LSMSpec(type="lsm")}


@pytest.mark.parametrize("controller", sorted(TUNED))
def test_library_defaults_are_the_pinned_tuned_values(controller):
    spec = SPECS[controller]
    assert {k: getattr(spec, k) for k in TUNED[controller]} == TUNED[controller]


def test_the_pinned_values_are_the_committed_tuning_pass_winners():
    summary = json.loads((ROOT / "experiments" / "tuning-pass.json").read_text())
    winners = {c: e["settings"] for c, e in summary["controllers"].items() if e.get("winner")}
    assert winners == TUNED
    assert summary["rule"].startswith("the candidate with the highest mean held-out score")
