"""The outer loops' shared contract: ask/tell bookkeeping, payloads and a JSON state that
resumes to the identical loop."""

from __future__ import annotations

import json
import math

import pytest
from modgait.sim.robot import descriptors as d
from modgait.sim.robot.genome import check_body
from modgait.taskmanager.coevolution import (
    BodyGA,
    BodyGAOptions,
    LoopStateError,
    MapElites,
    MapElitesOptions,
    restore,
)
from modgait.taskmanager.optimisers import TellMismatchError

SMALL = {
    "map-elites": lambda seed: MapElites(
        seed, MapElitesOptions(bins=(5, 5), initial_size=8, batch_size=6, max_modules=16)
    ),
    "body-ga": lambda seed: BodyGA(
        seed, BodyGAOptions(population_size=8, elitism=2, max_modules=16)
    ),
}


def score(body) -> float | None:
    """A cheap stand-in for a learned brain's score, a pure function of the body."""
    values = d.describe(body)
    if values["coverage"] < 0.1:
        return None  # some evaluations fail
    return values["symmetry"] + 0.5 * values["joints"] - 0.1 * values["coverage"]


def step(loop) -> None:
    bodies = loop.ask()
    loop.tell(
        bodies,
        [score(b) for b in bodies],
        [{"n": loop.evaluations + i} for i in range(len(bodies))],
    )


def roundtrip(loop):
    return restore(json.loads(json.dumps(loop.to_state(), allow_nan=False)))


@pytest.mark.parametrize("name", sorted(SMALL))
@pytest.mark.parametrize("stop", [1, 3])
def test_serialise_restore_continue_gives_the_uninterrupted_loop(name, stop):
    straight = SMALL[name](11)
    for _ in range(6):
        step(straight)
    resumed = SMALL[name](11)
    for _ in range(stop):
        step(resumed)
    resumed = roundtrip(resumed)
    resumed.ask()  # a crash between ask and tell: the pending batch is in the state
    resumed = roundtrip(resumed)
    for _ in range(6 - stop):
        step(resumed)
    assert resumed.to_state() == straight.to_state()
    assert resumed.evaluations == straight.evaluations > 0


@pytest.mark.parametrize("name", sorted(SMALL))
def test_same_seed_same_loop_and_another_seed_another(name):
    a, b, c = SMALL[name](5), SMALL[name](5), SMALL[name](6)
    for _ in range(3):
        step(a), step(b), step(c)
    assert a.to_state() == b.to_state()
    assert a.to_state()["pending"] is None
    assert [x.body for x in a._kept()] != [x.body for x in c._kept()]


@pytest.mark.parametrize("name", sorted(SMALL))
def test_every_asked_body_is_valid_within_the_loops_limits(name):
    loop = SMALL[name](2)
    for _ in range(4):
        for body in loop.ask():
            layout = check_body(body, loop.limits)
            assert len(layout.modules) <= 16
        step(loop)


@pytest.mark.parametrize("name", sorted(SMALL))
def test_ask_again_before_tell_is_the_same_batch_and_tell_checks_it(name):
    loop = SMALL[name](3)
    first = loop.ask()
    assert loop.ask() == first
    with pytest.raises(TellMismatchError, match="bodies"):
        loop.tell(first[:-1], [1.0] * (len(first) - 1))
    with pytest.raises(TellMismatchError, match="body #0 is not"):
        loop.tell([first[1], *first[1:]], [1.0] * len(first))
    with pytest.raises(TellMismatchError, match="payload #0 is not plain JSON"):
        loop.tell(first, [1.0] * len(first), [{"x": math.nan}] + [None] * (len(first) - 1))
    with pytest.raises(TellMismatchError, match=r"\+inf"):
        loop.tell(first, [math.inf] * len(first))
    # bodies may come back as JSON (through the service)
    loop.tell([b.model_dump(mode="json") for b in first], [1.0] * len(first))
    with pytest.raises(TellMismatchError, match="without a pending"):
        loop.tell(first, [1.0] * len(first))


@pytest.mark.parametrize("name", sorted(SMALL))
def test_children_carry_their_first_parents_payload(name):
    loop = SMALL[name](4)
    assert loop.pending_parents == [None] * len(loop.ask())  # random bodies have no parent
    step(loop)
    kept = [s.payload for s in loop._kept()]
    parents = loop.pending_parents
    assert parents and all(p is None or p in kept for p in parents)
    assert any(p is not None for p in parents)
    before = json.dumps([s.payload for s in loop._kept()])
    for p in parents:
        if p is not None:
            p["n"] = -1  # the caller's edit of its copy stays its own
    assert json.dumps([s.payload for s in loop._kept()]) == before


def test_a_state_that_does_not_restore_names_its_field():
    loop = SMALL["map-elites"](1)
    step(loop)
    state = loop.to_state()
    with pytest.raises(LoopStateError, match="algorithm"):
        restore({**state, "algorithm": "pickle"})
    with pytest.raises(LoopStateError, match="version"):
        restore({**state, "version": 99})
    moved = json.loads(json.dumps(state))
    moved["archive"][0]["cell"] = [4 - c for c in moved["archive"][0]["cell"]]
    with pytest.raises(LoopStateError, match="belongs elsewhere"):
        restore(moved)
    with pytest.raises(LoopStateError, match="bins"):
        restore({**state, "options": {**state["options"], "bins": [0, 5]}})
    with pytest.raises(LoopStateError, match="archive"):
        restore({k: v for k, v in state.items() if k != "archive"})
