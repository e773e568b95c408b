"""bench/physics_settings.py can run the settings study with another servo model, its scores
kept apart from the committed study's (whose cache records carry no servo)."""

from __future__ import annotations

import json
from pathlib import Path

from modgait.sim.gaits import quadruped_cpg_walk

from bench import physics_settings as ps


def test_a_servo_study_scores_with_its_servo_and_caches_apart(tmp_path: Path) -> None:
    setting = "1/240 s, 100 Hz, 10 it"
    r = ps._score(setting, 0.5, 0, quadruped_cpg_walk(), "envelope")
    assert r["servo"] == "envelope" and r["fitness"] > -1.0
    assert ps.problem(setting, 0.5, "envelope").sim.servo == "envelope"
    study = ps._score(setting, 0.5, 0, quadruped_cpg_walk())
    assert "servo" not in study and ps.problem(setting, 0.5).sim.servo == "position"
    cache = tmp_path / "cache.jsonl"
    cache.write_text(json.dumps(study) + "\n" + json.dumps(r) + "\n")
    assert ps.load_cache(cache)[ps._key(setting, 0.5, 0)]["fitness"] == study["fitness"]
    assert ps.load_cache(cache, "envelope")[ps._key(setting, 0.5, 0)]["fitness"] == r["fitness"]


def test_the_committed_cache_is_still_the_idealised_study() -> None:
    cache = Path(ps.ROOT) / "experiments" / "physics-settings.cache.jsonl"
    assert len(ps.load_cache(cache)) > 0 and ps.load_cache(cache, "envelope") == {}
