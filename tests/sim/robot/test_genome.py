"""Body genomes: every operator gives a valid body or a stated rejection, deterministically."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from modgait.sim.robot import ModuleSpec, RobotError, build_layout
from modgait.sim.robot import genome as g
from modgait.sim.robot.presets import cross_body, hexapod_body, quadruped_body, snake_body
from modgait.sim.robot.spec import FACES_BY_TYPE

PRESETS = {
    "snake": snake_body(4),
    "snake2": snake_body(2),
    "vertebra_snake": snake_body(3, "vertebra"),
    "quadruped": quadruped_body(),
    "cross": cross_body(),
    "hexapod": hexapod_body(),
}
OPERATORS = [*g.MUTATIONS, "crossover", "mutate"]
FAST = settings(max_examples=40, deadline=None)


@st.composite
def start(draw: st.DrawFn) -> tuple[ModuleSpec, g.BodyLimits]:
    """A preset and limits it fits in (some of them tight)."""
    body = PRESETS[draw(st.sampled_from(sorted(PRESETS)))]
    layout = build_layout(body)
    limits = g.BodyLimits(
        max_modules=draw(st.integers(len(layout.modules), 40)),
        max_dofs=draw(st.integers(layout.n_dofs, 24)),
    )
    return body, limits


def run(
    body: ModuleSpec, limits: g.BodyLimits, ops: list[str], seed: int
) -> list[tuple[str, ModuleSpec | str]]:
    """Apply ``ops`` in turn; each step's body or the rejection's reason."""
    rng = np.random.default_rng(seed)
    partner = PRESETS["quadruped"] if is_within(PRESETS["quadruped"], limits) else body
    out: list[tuple[str, ModuleSpec | str]] = []
    for op in ops:
        try:
            if op == "crossover":
                child = g.crossover(body, partner, rng, limits)
                partner = body
            elif op == "mutate":
                child = g.mutate(body, rng, limits)
            else:
                child = g.MUTATIONS[op](body, rng, limits)
        except g.GenomeError as exc:
            out.append((op, f"{exc.operator}|{exc.reason}"))
            continue
        out.append((op, child))
        body = child
    return out


def is_within(body: ModuleSpec, limits: g.BodyLimits) -> bool:
    return g.is_valid(body, limits)


@FAST
@given(
    start(), st.lists(st.sampled_from(OPERATORS), min_size=1, max_size=12), st.integers(0, 2**32)
)
def test_every_child_is_a_valid_body_or_a_stated_rejection(start, ops, seed):
    body, limits = start
    for op, result in run(body, limits, ops, seed):
        if isinstance(result, str):
            operator, reason = result.split("|", 1)
            assert operator == op and reason
        else:
            layout = g.check_body(result, limits)  # raises if invalid
            assert len(layout.modules) <= limits.max_modules
            assert 1 <= layout.n_dofs <= limits.max_dofs
            assert len({m.cell for m in layout.modules}) == len(layout.modules)
            # the genome is the problem's body JSON: it survives a round trip unchanged
            assert ModuleSpec.model_validate_json(result.model_dump_json()) == result


@FAST
@given(start(), st.lists(st.sampled_from(OPERATORS), min_size=1, max_size=8), st.integers(0, 2**32))
def test_same_seed_same_children(start, ops, seed):
    body, limits = start

    def dumped(results):
        return [(op, r if isinstance(r, str) else r.model_dump_json()) for op, r in results]

    assert dumped(run(body, limits, ops, seed)) == dumped(run(body, limits, ops, seed))


@FAST
@given(start(), st.lists(st.sampled_from([*g.MUTATIONS]), max_size=6), st.integers(0, 2**32))
def test_crossover_of_a_body_with_itself_is_itself(start, ops, seed):
    body, limits = start
    bodies = [r for _, r in run(body, limits, ops, seed) if not isinstance(r, str)]
    mutant = bodies[-1] if bodies else body
    rng = np.random.default_rng(seed)
    assert g.crossover(mutant, mutant, rng, limits) == mutant


@FAST
@given(st.sampled_from(sorted(PRESETS)), st.sampled_from(sorted(PRESETS)), st.integers(0, 2**32))
def test_crossover_takes_one_subtree_of_the_second_parent_at_its_place(a_name, b_name, seed):
    a, b = PRESETS[a_name], PRESETS[b_name]
    try:
        child = g.crossover(a, b, np.random.default_rng(seed))
    except g.GenomeError as exc:
        assert exc.operator == "crossover" and exc.reason
        return
    if a == b:
        assert child == a
        return
    # some one face of a module of ``a`` holds ``b``'s subtree at that place, and putting
    # ``a``'s own subtree back there gives ``a``: nothing else changed
    slots = [
        (*path, face)
        for path in g.module_paths(a)
        for face in FACES_BY_TYPE[g.module_at(a, path).type]
        if g.module_at(child, path) is not None
    ]
    assert any(
        g.module_at(child, slot) == g.module_at(b, slot)
        and g.module_at(a, slot) != g.module_at(b, slot)
        and g.replace_at(child, slot, g.module_at(a, slot)) == a
        for slot in slots
    )


def count(body: ModuleSpec) -> int:
    return len(g.module_paths(body))


@FAST
@given(start(), st.integers(0, 2**32))
def test_each_mutation_does_what_it_says(start, seed):
    body, limits = start
    rng = np.random.default_rng(seed)
    n = count(body)
    attempts = {
        "add_module": lambda c: count(c) == n + 1,
        "remove_module": lambda c: count(c) < n,
        "grow_limb": lambda c: n + 2 <= count(c) <= n + 2 * g.MAX_LIMB_SEGMENTS,
    }
    for name, check in attempts.items():
        try:
            child = g.MUTATIONS[name](body, rng, limits)
        except g.GenomeError:
            continue
        assert check(child), name
    paths = g.module_paths(body)
    for name, field in (("swap_module", "type"), ("change_orientation", "orientation")):
        try:
            child = g.MUTATIONS[name](body, rng, limits)
        except g.GenomeError:
            continue
        assert g.module_paths(child) == paths  # same tree shape
        differing = [
            p
            for p in paths
            if getattr(g.module_at(child, p), field) != getattr(g.module_at(body, p), field)
        ]
        assert len(differing) == 1, name


def test_rejections_name_the_operator_and_the_reason():
    rng = np.random.default_rng(0)
    one_hinge = ModuleSpec.model_validate(
        {"type": "core", "children": {"front": {"type": "hinge"}}}
    )
    with pytest.raises(g.GenomeError, match="remove_module: .*last joint") as exc:
        g.remove_module(one_hinge, rng)
    assert isinstance(exc.value, RobotError)  # callers that catch RobotError see it too
    full = g.BodyLimits(max_modules=2, max_dofs=1)
    with pytest.raises(g.GenomeError, match="add_module: .*max_modules"):
        g.add_module(one_hinge, rng, full)
    with pytest.raises(g.GenomeError, match="grow_limb: no room"):
        g.grow_limb(one_hinge, rng, full)
    # a hinge cannot become a block (no joint left) and there is nothing else to swap
    with pytest.raises(g.GenomeError, match="swap_module: none of 2 candidate"):
        g.swap_module(one_hinge, rng, full)
    with pytest.raises(RobotError, match="more than 2 modules"):
        g.mutate(snake_body(4), rng, full)  # the parent itself is outside the limits


def test_add_module_uses_only_empty_cells():
    # a ring of blocks around the core's front block leaves its faces' cells taken
    body = snake_body(1)
    layout = build_layout(body)
    occupied = {m.cell for m in layout.modules}
    for path, face in g.free_slots(layout):
        child = g.replace_at(body, (*path, face), ModuleSpec(type="block"))
        new = {m.cell for m in build_layout(child).modules} - occupied
        assert len(new) == 1
    # the hinge's only face holds the block: it offers no slot; the block's back faces the hinge
    assert ((("front",), "front")) not in g.free_slots(layout)
    assert ((("front", "front"), "back")) not in g.free_slots(layout)


@FAST
@given(st.integers(0, 2**32), st.integers(2, 40), st.integers(1, 24))
def test_random_bodies_are_valid_and_seeded(seed, max_modules, max_dofs):
    limits = g.BodyLimits(max_modules=max_modules, max_dofs=max_dofs)
    body = g.random_body(np.random.default_rng(seed), limits)
    g.check_body(body, limits)
    assert g.random_body(np.random.default_rng(seed), limits) == body


def test_limits_are_checked():
    with pytest.raises(ValueError, match="max_modules"):
        g.BodyLimits(max_modules=1)
    with pytest.raises(ValueError, match="max_dofs"):
        g.BodyLimits(max_dofs=0)
    with pytest.raises(ValueError, match="max_modules must be in 2..40"):
        g.BodyLimits(max_modules=41)  # a problem would refuse such a body
    with pytest.raises(ValueError, match="max_dofs must be in 1..24"):
        g.BodyLimits(max_dofs=25)


def test_evolved_bodies_are_problems_that_simulate_the_same_twice():
    from modgait import sim

    rng = np.random.default_rng(34)
    body = quadruped_body()
    for _ in range(6):
        body = g.mutate(body, rng)
    bodies = [body, g.crossover(quadruped_body(), hexapod_body(), rng), g.random_body(rng)]
    for child in bodies:
        problem = {
            "kind": "locomotion",
            "robot": {"body": child.model_dump(mode="json")},
            "controller": {"type": "cpg"},
            "sim": {"duration_s": 1.0},
        }
        parsed = sim.parse_problem(problem)  # what the server checks at a run's creation
        params = rng.uniform(-1, 1, parsed.dimension)
        first, second = sim.evaluate(problem, params, 1), sim.evaluate(problem, params, 1)
        assert np.isfinite(first.fitness) and first.fitness == second.fitness
