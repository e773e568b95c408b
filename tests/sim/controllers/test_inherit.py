"""Lamarckian inheritance: shared joints keep the parent's values, new joints draw fresh."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from modgait.sim.controllers import CPGController, CPGSpec, FourierSpec, LSMSpec
from modgait.sim.controllers.inherit import inherit_params, shared_dofs
from modgait.sim.robot import ModuleSpec, build_layout
from modgait.sim.robot import genome as g
from modgait.sim.robot.presets import quadruped_body

SPECS = [
    CPGSpec(type="cpg"),
    CPGSpec(type="cpg", shared_offset=True, phase_span=2.0),
    FourierSpec(type="fourier"),
    LSMSpec(type="lsm"),
]
THREE = ModuleSpec.model_validate(
    {
        "type": "core",
        "children": {
            "front": {"type": "hinge", "children": {"front": {"type": "block"}}},
            "back": {"type": "hinge"},
            "left": {"type": "vertebra"},
        },
    }
)  # DoFs: core/front#0, core/back#0, core/left#0, core/left#1


def params_for(spec, layout, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, spec.dimension(layout))


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: f"{s.type}")
def test_a_child_equal_to_its_parent_inherits_the_vector_bit_for_bit(spec):
    layout = build_layout(quadruped_body())
    parent = params_for(spec, layout)
    child = inherit_params(spec, layout, parent, layout, np.random.default_rng(1))
    assert np.array_equal(child, parent)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32), st.sampled_from(range(len(SPECS))))
def test_shared_joints_keep_their_values_and_new_ones_are_seeded(seed, which):
    spec = SPECS[which]
    rng = np.random.default_rng(seed)
    body = quadruped_body()
    child_body = g.mutate(body, rng)
    parent_layout, child_layout = build_layout(body), build_layout(child_body)
    parent = params_for(spec, parent_layout, seed)
    child = inherit_params(spec, parent_layout, parent, child_layout, np.random.default_rng(seed))
    assert child.shape == (spec.dimension(child_layout),)
    assert np.all(np.abs(child) <= 1.0)
    again = inherit_params(spec, parent_layout, parent, child_layout, np.random.default_rng(seed))
    assert np.array_equal(child, again)
    match = shared_dofs(parent_layout, child_layout)
    if isinstance(spec, CPGSpec):
        n, m = parent_layout.n_dofs, child_layout.n_dofs
        assert child[0] == parent[0]  # the frequency
        for i, j in enumerate(match):
            if j is not None:
                assert child[1 + i] == parent[1 + j]  # amplitude
                if not spec.shared_offset:
                    assert child[1 + m + i] == parent[1 + n + j]  # offset
    else:
        block = spec.dimension(1)
        for i, j in enumerate(match):
            if j is not None:
                assert np.array_equal(
                    child[i * block : (i + 1) * block], parent[j * block : (j + 1) * block]
                )


def controller(spec, layout, params):
    lo, hi = layout.joint_ranges()
    return CPGController(spec, params, lo, hi, layout.edges)


@pytest.mark.parametrize("phase_span", [1.0, 2.0])
def test_cpg_phase_lags_survive_a_new_first_joint(phase_span):
    spec = CPGSpec(type="cpg", phase_span=phase_span)
    parent_layout = build_layout(THREE)
    # the front hinge becomes a block: the child's first DoF is the parent's second
    child_body = g.replace_at(
        THREE, ("front",), THREE.children["front"].model_copy(update={"type": "block"})
    )
    child_layout = build_layout(child_body)
    assert shared_dofs(parent_layout, child_layout) == [1, 2, 3]
    parent = params_for(spec, parent_layout, 3)
    child = inherit_params(spec, parent_layout, parent, child_layout, np.random.default_rng(0))
    psi_parent = controller(spec, parent_layout, parent).phase
    psi_child = controller(spec, child_layout, child).phase
    lags_parent = psi_parent[2:] - psi_parent[1]
    lags_child = psi_child[1:] - psi_child[0]
    assert np.allclose(np.angle(np.exp(1j * (lags_child - lags_parent))), 0.0, atol=1e-12)


def test_bad_parent_params_are_refused():
    layout = build_layout(THREE)
    spec = CPGSpec(type="cpg")
    with pytest.raises(ValueError, match="expected 12 values, got 3"):
        inherit_params(spec, layout, np.zeros(3), layout, np.random.default_rng(0))
    with pytest.raises(ValueError, match="not all finite"):
        inherit_params(spec, layout, np.full(12, np.nan), layout, np.random.default_rng(0))
