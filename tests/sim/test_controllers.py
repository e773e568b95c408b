"""Controllers: dimension, bounds, periodicity, control-rate independence, reservoir."""

from __future__ import annotations

import numpy as np
import pytest
from modgait.sim.controllers import CPGSpec, FourierSpec, LSMSpec, make_controller
from modgait.sim.controllers.lsm import reservoir, run_reservoir
from modgait.sim.gaits import frequency_param, quadruped_cpg_walk
from modgait.sim.robot import build_layout
from modgait.sim.robot.presets import quadruped_body, snake_body

QUAD = build_layout(quadruped_body())
LOWER, UPPER = QUAD.joint_ranges()
SPECS = {
    "fourier": FourierSpec(type="fourier"),
    "cpg": CPGSpec(type="cpg"),
    "lsm": LSMSpec(type="lsm"),
}
WALK = quadruped_cpg_walk()  # docs/sim.md: the hand-made walk, for the default CPG


def run(ctrl, dt: float, seconds: float) -> np.ndarray:
    ctrl.initial_targets()
    return np.array([ctrl.step(dt) for _ in range(int(round(seconds / dt)))])


@pytest.mark.parametrize("name", ["fourier", "cpg", "lsm"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_targets_bounded_and_moving(name: str, seed: int) -> None:
    spec = SPECS[name]
    x = np.random.default_rng(seed).uniform(-1, 1, spec.dimension(QUAD.n_dofs))
    ctrl = make_controller(spec, x, QUAD)
    q0 = ctrl.initial_targets()
    assert q0.shape == (4,)
    traj = run(ctrl, 0.01, 12.0)
    assert traj.shape == (1200, 4)
    assert np.all(np.isfinite(traj))
    assert np.all(traj >= LOWER - 1e-12) and np.all(traj <= UPPER + 1e-12)
    tail = traj[-400:]
    assert (tail.max(axis=0) - tail.min(axis=0)).max() > 0.05  # still oscillating at the end


def test_fourier_is_periodic_with_base_frequency() -> None:
    spec = FourierSpec(type="fourier", frequency_hz=1.25)
    x = np.random.default_rng(5).uniform(-1, 1, 20)
    ctrl = make_controller(spec, x, QUAD)
    t = np.linspace(0, 3, 50)
    np.testing.assert_allclose(ctrl.targets_at(t), ctrl.targets_at(t + 0.8), atol=1e-12)
    zero = make_controller(spec, np.zeros(20), QUAD)
    assert np.all(zero.targets_at(t) == 0.0)
    # offset only: c = 1 gives half of the half range
    offset = make_controller(spec, np.tile([1, 0, 0, 0, 0], 4), QUAD)
    np.testing.assert_allclose(offset.targets_at(0.7), UPPER / 2)


def test_cpg_locks_to_phase_biases_and_period() -> None:
    x = np.array(WALK, dtype=float)
    x[0] = frequency_param(SPECS["cpg"], 2.5)  # 2.5 Hz: a period of exactly 40 ticks of 10 ms
    ctrl = make_controller(SPECS["cpg"], x, QUAD)
    assert ctrl.frequency_hz == pytest.approx(2.5)
    traj = run(ctrl, 0.01, 8.0)
    np.testing.assert_allclose(traj[500:720], traj[580:800], atol=1e-9)  # periodic (2 periods) once converged
    assert not np.allclose(
        traj[500:540], traj[520:560], atol=1e-3
    )  # ... and not with a shorter period
    # phase lags of the walk: 0, pi/2, pi, -pi/2 relative to the first leg
    phases = ctrl._u + ctrl.phase
    lags = np.angle(np.exp(1j * (phases - phases[0])))
    np.testing.assert_allclose(lags, [0, np.pi / 2, np.pi, -np.pi / 2], atol=1e-6)
    # amplitude and offset converged to the parameters (R = h, X = -0.3 h/2)
    np.testing.assert_allclose(ctrl._yr[0], UPPER, atol=1e-9)
    np.testing.assert_allclose(ctrl._yx[0], -0.3 * UPPER / 2, atol=1e-9)


def test_cpg_control_rate_independent() -> None:
    a = make_controller(SPECS["cpg"], WALK, QUAD)
    b = make_controller(SPECS["cpg"], WALK, QUAD)
    fast = run(a, 0.01, 3.0)[-1]  # 100 Hz
    slow = run(b, 1 / 30, 3.0)[-1]  # 30 Hz, same end time
    np.testing.assert_allclose(fast, slow, atol=1e-3)


def test_cpg_coupling_restores_the_pattern() -> None:
    ctrl = make_controller(SPECS["cpg"], WALK, QUAD)
    ctrl.initial_targets()
    run(ctrl, 0.01, 3.0)
    ctrl._u = ctrl._u + np.array([0.0, 0.8, -0.6, 0.4])  # kick the phases off the pattern
    ctrl._locked = False
    for _ in range(300):
        ctrl.step(0.01)
    phases = ctrl._u + ctrl.phase
    lags = np.angle(np.exp(1j * (phases - phases[0])))
    np.testing.assert_allclose(lags, [0, np.pi / 2, np.pi, -np.pi / 2], atol=1e-4)
    uncoupled = make_controller(CPGSpec(type="cpg", coupling_weight=0.0), WALK, QUAD)
    uncoupled.initial_targets()
    uncoupled._u = uncoupled._u + np.array([0.0, 0.8, -0.6, 0.4])
    for _ in range(300):
        uncoupled.step(0.01)
    assert np.ptp(uncoupled._u) == pytest.approx(1.4)  # without coupling the kick stays


def test_cpg_feedback_changes_phase() -> None:
    spec = CPGSpec(type="cpg", feedback_gain=1.0)
    ctrl = make_controller(spec, WALK, QUAD)
    assert ctrl.uses_feedback
    ctrl.initial_targets()
    for _ in range(200):  # joints reported blocked: qd = 0
        out = ctrl.step(0.01, np.zeros(4))
    assert np.all(np.isfinite(out))
    free = make_controller(SPECS["cpg"], WALK, QUAD)
    free.initial_targets()
    for _ in range(200):
        free.step(0.01)
    assert not np.allclose(ctrl._u, free._u)


@pytest.mark.parametrize("name", ["fourier", "cpg", "lsm"])
def test_plan_equals_stepping(name: str) -> None:
    spec = SPECS[name]
    x = np.random.default_rng(9).uniform(-1, 1, spec.dimension(4))
    periods = np.array([3, 2, 3, 2, 2] * 40) / 240.0
    a = make_controller(spec, x, QUAD)
    a.initial_targets()
    stepped = np.array([a.step(float(p)) for p in periods])
    b = make_controller(spec, x, QUAD)
    b.initial_targets()
    np.testing.assert_allclose(b.plan_targets(periods), stepped, rtol=0, atol=1e-12)


@pytest.mark.parametrize("counts", [[2, 2, 3, 2, 3], [8], [4, 5, 5, 5, 5]])
@pytest.mark.parametrize("shared", [False, True])
def test_cpg_plan_state_is_stepped_state_bit_for_bit(counts: list[int], shared: bool) -> None:
    """plan_targets does the locked ticks in bulk (the phases as one cumulative sum, the
    amplitude/offset state copied once it cycles with the periods): every tick's x, r, u
    and the final state are those of stepping tick by tick, bit for bit, over a 20 s run
    whose last period is short (the cycle breaks there)."""
    spec = CPGSpec(type="cpg", shared_offset=shared, offset_span=2.0 if shared else 1.0)
    x = np.random.default_rng(4).uniform(-1, 1, spec.dimension(4))
    steps_per_s = 480 if counts == [4, 5, 5, 5, 5] else 240  # 1/480 s at 100 Hz, else 1/240 s
    n = int(20 * steps_per_s / np.mean(counts))
    periods = np.array((counts * n)[:n] + [1], float) / steps_per_s
    stepped = make_controller(spec, x, QUAD)
    stepped.initial_targets()
    rows = []
    for dt in periods.tolist():
        stepped._advance(dt)
        rows.append((stepped._yx[0].copy(), stepped._yr[0].copy(), stepped._u.copy()))
    planned = make_controller(spec, x, QUAD)
    planned.initial_targets()
    theta = planned.plan_targets(periods)
    assert planned._locked and stepped._locked  # the bulk path ran
    for a, b in ((planned._u, stepped._u), (planned._yr, stepped._yr), (planned._yx, stepped._yx)):
        assert a.tobytes() == b.tobytes()
    xs, rs, us = (np.array(c) for c in zip(*rows, strict=True))
    expect = np.minimum(np.maximum(xs + rs * np.cos(us + planned.phase), LOWER), UPPER)
    assert theta.tobytes() == expect.tobytes()


@pytest.mark.parametrize("neurons", [5, 20])
@pytest.mark.parametrize("seed", range(6))
def test_reservoir_keeps_oscillating(neurons: int, seed: int) -> None:
    w, x0, tau = reservoir(neurons, 1.5, 1.0, seed)
    states = run_reservoir(w, x0, tau, 0.01, 3000)  # 30 s
    early = states[500:1000]
    late = states[-500:]
    swing_early = (early.max(axis=0) - early.min(axis=0)).max()
    swing_late = (late.max(axis=0) - late.min(axis=0)).max()
    assert swing_late > 0.2  # no fixed point
    assert swing_late > 0.5 * swing_early  # not decaying
    assert np.all(np.abs(states) <= 1.0)


def test_reservoir_is_deterministic_per_seed() -> None:
    a = reservoir.__wrapped__(5, 1.5, 1.0, 3)
    b = reservoir.__wrapped__(5, 1.5, 1.0, 3)
    c = reservoir.__wrapped__(5, 1.5, 1.0, 4)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not np.array_equal(a[0], c[0])


def test_lsm_output_uses_report_readout() -> None:
    spec = LSMSpec(type="lsm")
    x = np.random.default_rng(1).uniform(-1, 1, 20)
    ctrl = make_controller(spec, x, QUAD)
    q0 = ctrl.initial_targets()
    w, x0, _ = reservoir(5, 1.5, 1.0, 0)
    expected = np.clip(np.pi / 2 * np.tanh(2.0 * x.reshape(4, 5) @ x0), LOWER, UPPER)
    np.testing.assert_allclose(q0, expected)


@pytest.mark.parametrize("name", ["fourier", "cpg", "lsm"])
def test_bad_params(name: str) -> None:
    spec = SPECS[name]
    n = spec.dimension(4)
    with pytest.raises(ValueError, match=f"expected {n} values, got {n - 1}"):
        make_controller(spec, np.zeros(n - 1), QUAD)
    bad = np.zeros(n)
    bad[2] = np.nan
    with pytest.raises(ValueError, match="value 2 is not finite"):
        make_controller(spec, bad, QUAD)
    bad[2] = np.inf
    with pytest.raises(ValueError, match="not finite"):
        make_controller(spec, bad, QUAD)


def test_vertebra_snake_dimensions() -> None:
    layout = build_layout(snake_body(3, "vertebra"))
    for name, spec in SPECS.items():
        x = np.zeros(spec.dimension(layout.n_dofs))
        ctrl = make_controller(spec, x, layout)
        assert ctrl.initial_targets().shape == (6,), name
        lo, hi = layout.joint_ranges()
        assert np.all(hi == pytest.approx(np.pi / 4))


def test_cpg_default_frequency_range_is_the_tuned_one() -> None:
    """1.5-3 Hz (experiments/results.md, Tuning pass): the range the tuning pass picked; changing it
    changes what every stored-by-default vector means, so it is pinned here, in
    tests/sim/test_tuned_defaults.py and in docs/sim.md."""
    spec = CPGSpec(type="cpg")
    assert (spec.freq_min_hz, spec.freq_max_hz) == (1.5, 3.0)
    low, mid, high = (make_controller(spec, np.r_[p, np.zeros(11)], QUAD).frequency_hz for p in (-1, 0, 1))
    assert (low, mid, high) == pytest.approx((1.5, 2.25, 3.0))


def test_hand_made_walk_is_the_same_gait_under_any_frequency_range() -> None:
    """modgait.sim.gaits encodes the walk's 1.55 Hz for the spec it is given, so the yardstick
    does not change meaning when the default range does."""
    old = CPGSpec(type="cpg", freq_min_hz=0.2, freq_max_hz=2.0)
    assert quadruped_cpg_walk(old) == [0.5, 1, 1, 1, 1, -0.3, -0.3, -0.3, -0.3, 0.5, 1, -0.5]
    a = make_controller(old, quadruped_cpg_walk(old), QUAD)
    b = make_controller(SPECS["cpg"], quadruped_cpg_walk(), QUAD)
    assert a.frequency_hz == pytest.approx(b.frequency_hz) == pytest.approx(1.55)
    np.testing.assert_allclose(run(a, 0.01, 3.0), run(b, 0.01, 3.0), atol=1e-9)
    with pytest.raises(ValueError, match="outside"):
        quadruped_cpg_walk(CPGSpec(type="cpg", freq_min_hz=2.0, freq_max_hz=3.0))


def test_cpg_phase_span_default_is_the_one_period_mapping() -> None:
    """phase_span 1 (the default) keeps psi = p pi exactly, so stored vectors keep their gait."""
    assert CPGSpec(type="cpg").phase_span == 1.0
    x = np.random.default_rng(3).uniform(-1, 1, 12)
    ctrl = make_controller(SPECS["cpg"], x, QUAD)
    assert np.array_equal(ctrl.phase, np.concatenate([[0.0], np.pi * x[9:]]))


def test_cpg_phase_span_two_puts_every_lag_inside_the_box() -> None:
    """With span 2, psi = 2 pi p: antiphase (pi) is p = 0.5, not the box's edge, and the
    hand-made walk encoded for the span is the same gait (same targets, bit for bit)."""
    wide = CPGSpec(type="cpg", phase_span=2.0)
    walk = quadruped_cpg_walk(wide)
    assert walk[9:] == [0.25, 0.5, -0.25]
    assert max(abs(p) for p in walk[9:]) < 1.0
    a = make_controller(wide, walk, QUAD)
    b = make_controller(SPECS["cpg"], WALK, QUAD)
    np.testing.assert_array_equal(a.phase, b.phase)
    np.testing.assert_array_equal(run(a, 0.01, 3.0), run(b, 0.01, 3.0))
    x = np.random.default_rng(4).uniform(-1, 1, 12)
    c = make_controller(wide, x, QUAD)
    np.testing.assert_allclose(c.phase[1:], 2.0 * np.pi * x[9:])


@pytest.mark.parametrize("span", [0.5, 2.5, "2"])
def test_cpg_phase_span_is_validated(span: object) -> None:
    from modgait.sim.problem import ProblemError, parse_problem

    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"},
               "controller": {"type": "cpg", "phase_span": span}}
    with pytest.raises(ProblemError, match="phase_span"):
        parse_problem(problem)


def test_cpg_offset_span_reaches_the_whole_joint_range() -> None:
    """offset_span 1 (default): X = p h / 2 exactly; 2: X = p h, the whole range."""
    assert CPGSpec(type="cpg").offset_span == 1.0
    x = np.random.default_rng(6).uniform(-1, 1, 12)
    base = make_controller(SPECS["cpg"], x, QUAD)
    assert np.array_equal(base.offset, (UPPER + LOWER) / 2 + x[5:9] * ((UPPER - LOWER) / 2) / 2.0)
    wide = make_controller(CPGSpec(type="cpg", offset_span=2.0), x, QUAD)
    np.testing.assert_allclose(wide.offset, 2.0 * base.offset)
    down = make_controller(CPGSpec(type="cpg", offset_span=2.0), np.r_[0, -np.ones(4), -np.ones(4), 0, 0, 0], QUAD)
    traj = run(down, 0.01, 2.0)  # zero amplitude, offset -1: the legs settle at the lower stop
    np.testing.assert_allclose(traj[-1], LOWER, atol=1e-6)


def test_cpg_shared_offset_is_one_coordinate_for_every_joint() -> None:
    """shared_offset: 9 parameters on the quadruped, the one offset given to every joint;
    the same as the per-DoF vector that repeats it (so the gait family is a subset)."""
    from modgait.sim.problem import parse_problem

    shared = CPGSpec(type="cpg", shared_offset=True)
    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"},
               "controller": {"type": "cpg", "shared_offset": True}}
    assert parse_problem(problem).dimension == 9
    x = np.random.default_rng(7).uniform(-1, 1, 9)
    one = make_controller(shared, x, QUAD)
    full = np.r_[x[:5], [x[5]] * 4, x[6:]]
    per_dof = make_controller(SPECS["cpg"], full, QUAD)
    assert np.array_equal(one.offset, per_dof.offset) and np.array_equal(one.phase, per_dof.phase)
    np.testing.assert_array_equal(run(one, 0.01, 1.0), run(per_dof, 0.01, 1.0))
    walk = quadruped_cpg_walk(shared)
    assert len(walk) == 9 and walk[5] == quadruped_cpg_walk()[5]


def test_the_walk_keeps_its_offsets_under_a_wider_offset_span() -> None:
    base, wide = CPGSpec(type="cpg"), CPGSpec(type="cpg", offset_span=2.0)
    a = make_controller(base, np.array(quadruped_cpg_walk(base)), QUAD)
    b = make_controller(wide, np.array(quadruped_cpg_walk(wide)), QUAD)
    np.testing.assert_allclose(a.offset, b.offset)


@pytest.mark.parametrize("span", [0.9, 2.1, True])
def test_cpg_offset_span_is_validated(span: object) -> None:
    from modgait.sim.problem import ProblemError, parse_problem

    problem = {"kind": "locomotion", "robot": {"preset": "quadruped"},
               "controller": {"type": "cpg", "offset_span": span}}
    with pytest.raises(ProblemError, match="offset_span"):
        parse_problem(problem)
