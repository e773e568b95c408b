"""Hand-made gaits: reference parameter vectors written in physical terms, encoded for a
controller spec's parameterisation (so they stay the same gait when a default range
changes). Used as yardsticks by the tests, the benchmark and the experiment report.
"""

from __future__ import annotations

from modgait.sim.controllers.spec import CPGSpec

# The four-beat lateral-sequence walk of the quadruped (docs/sim.md): legs a quarter
# period apart (phases 0, pi/2, pi, -pi/2), full amplitude, legs pressed slightly down.
WALK_FREQUENCY_HZ = 1.55
_WALK_AMPLITUDES = [1.0, 1.0, 1.0, 1.0]  # (p+1)/2 of the half range: full
_WALK_OFFSETS = [-0.3, -0.3, -0.3, -0.3]  # p * h / 2
_WALK_PHASES = [0.5, 1.0, -0.5]  # psi_2..4 / pi


def frequency_param(spec: CPGSpec, frequency_hz: float) -> float:
    """The parameter in [-1, 1] that gives `frequency_hz` under `spec`'s range."""
    lo, hi = spec.freq_min_hz, spec.freq_max_hz
    if not lo <= frequency_hz <= hi:
        raise ValueError(f"{frequency_hz} Hz is outside the CPG's range [{lo}, {hi}] Hz")
    return 2.0 * (frequency_hz - lo) / (hi - lo) - 1.0


def quadruped_cpg_walk(spec: CPGSpec | None = None) -> list[float]:
    """The hand-made walk as a CPG vector for `spec` (default: CPG defaults, 12 parameters);
    its frequency, offsets and phases are encoded for the spec's range, offset span (one
    offset with ``shared_offset``: the walk's are equal) and phase span."""
    spec = spec or CPGSpec(type="cpg")
    phases = _WALK_PHASES if spec.phase_span == 1.0 else [p / spec.phase_span for p in _WALK_PHASES]
    offsets = _WALK_OFFSETS[:1] if spec.shared_offset else _WALK_OFFSETS
    if spec.offset_span != 1.0:
        offsets = [p / spec.offset_span for p in offsets]
    return [frequency_param(spec, WALK_FREQUENCY_HZ), *_WALK_AMPLITUDES, *offsets, *phases]
