"""Morphological descriptors: hand-derived values on the presets, bounds on random bodies."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from modgait.sim.robot import ModuleSpec, build_layout
from modgait.sim.robot import descriptors as d
from modgait.sim.robot import genome as g
from modgait.sim.robot.presets import cross_body, hexapod_body, quadruped_body, snake_body

# m modules; limbs: ends / (m - 1 - (m - 3) // 5); length of limbs: one-child modules /
# (m - 2); coverage: m / bounding box cells; joints: joints with a child / (m - 2)
EXPECTED = {
    # core + 4 x (hinge + block) in a line: m = 9, one end, 7 one-child modules, a 9x1x1
    # box, 4 moving hinges; all on one line, so no module is off the planes along it and
    # the plane across it has every module on one side: symmetry 0
    "snake": (
        snake_body(4),
        {
            "branching": 0,
            "limbs": Fraction(1, 7),
            "length_of_limbs": 1,
            "coverage": 1,
            "joints": Fraction(4, 7),
            "symmetry": 0,
        },
    ),
    # m = 11: 4 feet, 4 hinges with one child each (the side blocks carry two legs), a 5x3x1
    # box; mirror-symmetric left/right and front/back
    "quadruped": (
        quadruped_body(),
        {
            "branching": 0,
            "limbs": Fraction(4, 9),
            "length_of_limbs": Fraction(4, 9),
            "coverage": Fraction(11, 15),
            "joints": Fraction(4, 9),
            "symmetry": 1,
        },
    ),
    # m = 10: 4 feet / (9 - 1), 4 hinges / 8, a 5x5x2 box
    "cross": (
        cross_body(),
        {
            "branching": 0,
            "limbs": Fraction(1, 2),
            "length_of_limbs": Fraction(1, 2),
            "coverage": Fraction(1, 5),
            "joints": Fraction(1, 2),
            "symmetry": 1,
        },
    ),
    # m = 15: 6 feet / (14 - 2), 6 hinges / 13, a 3x5x1 box it fills
    "hexapod": (
        hexapod_body(),
        {
            "branching": 0,
            "limbs": Fraction(1, 2),
            "length_of_limbs": Fraction(6, 13),
            "coverage": 1,
            "joints": Fraction(6, 13),
            "symmetry": 1,
        },
    ),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_presets_have_their_hand_derived_descriptors(name):
    body, expected = EXPECTED[name]
    got = d.describe(body)
    assert set(got) == set(expected)
    for key, value in expected.items():
        assert got[key] == pytest.approx(float(value), abs=1e-12), key


def star(faces: tuple[str, ...]) -> ModuleSpec:
    return ModuleSpec.model_validate(
        {"type": "core", "children": {f: {"type": "hinge"} for f in faces}}
    )


def test_a_core_with_every_face_taken_branches_fully():
    full = star(("front", "back", "left", "right", "top", "bottom"))
    # m = 7: the core is the one cube that can be filled ((7 - 2) // 5 = 1); six ends of
    # at most six; no module has one child; a 3x3x3 box; no joint moves anything; every
    # module off a plane has its mirror
    assert d.describe(full) == pytest.approx(
        {
            "branching": 1.0,
            "limbs": 1.0,
            "length_of_limbs": 0.0,
            "coverage": 7 / 27,
            "joints": 0.0,
            "symmetry": 1.0,
        }
    )
    five = star(("front", "back", "left", "right", "top"))
    assert d.branching(five) == 0.0  # one face short: (6 - 2) // 5 = 0 possible
    assert d.symmetry(five) == 1.0  # the top hinge is on the x and y planes; both mirror
    lopsided = star(("front", "left"))
    assert d.symmetry(lopsided) == 0.0


def test_symmetry_needs_the_same_type_in_the_mirror_cell():
    body = ModuleSpec.model_validate(
        {"type": "core", "children": {"left": {"type": "hinge"}, "right": {"type": "vertebra"}}}
    )
    assert d.symmetry(body) == 0.0
    same = ModuleSpec.model_validate(
        {"type": "core", "children": {"left": {"type": "hinge"}, "right": {"type": "hinge"}}}
    )
    assert d.symmetry(same) == 1.0


def test_a_layout_and_its_body_describe_alike():
    body = hexapod_body()
    assert d.describe(build_layout(body)) == d.describe(body)


def test_bodies_past_a_problems_limits_are_described_too():
    tail = snake_body(12, "vertebra").children["front"]  # 24 modules, 24 DoF
    longer = ModuleSpec(type="core", children={"front": tail, "back": tail})  # 49, 48 DoF
    # every module but the two ends has one child: 46 of m - 2 = 47
    assert d.length_of_limbs(longer) == pytest.approx(46 / 47)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32), st.integers(2, 40))
def test_every_descriptor_is_in_the_unit_interval(seed, modules):
    body = g.random_body(np.random.default_rng(seed), modules=modules)
    for name, value in d.describe(body).items():
        assert 0.0 <= value <= 1.0, (name, value, body.model_dump_json())
