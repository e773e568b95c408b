"""Controller specifications: the ``controller`` part of a problem (no physics, no state).

Each spec knows its parameter count for a robot (``dimension(layout)``) and names its
parameters (``parameter_names(layout)``, see ``sim.controllers.parameters``); the stateful
controllers live in ``sim.controllers.fourier`` / ``cpg`` / ``lsm`` and are created by
``sim.controllers.make_controller``. Parameters are always in [-1, 1]; the mapping to
physical values is documented on each model and in docs/sim.md.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from modgait.sim.controllers.parameters import Parameter, joint_names, named
from pydantic import BaseModel, ConfigDict, Field, model_validator


def _n_dofs(layout: Any) -> int:
    """A layout's DoF count (an int is taken as the count itself)."""
    return layout if isinstance(layout, int) else int(layout.n_dofs)


class _ControllerBase(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    def dimension(self, layout: Any) -> int:
        """Parameter count for a robot layout (or a DoF count)."""
        return self._dimension(_n_dofs(layout))

    def _dimension(self, n_dofs: int) -> int:  # pragma: no cover - overridden
        raise NotImplementedError


class FourierSpec(_ControllerBase):
    """theta_j(t) = h_j * (c_j/2 + sum_k (a_jk cos(2 pi k f t) + b_jk sin(2 pi k f t)) / H).

    Per DoF j: offset c_j, then (a_jk, b_jk) for k = 1..H; h_j is the half range of the
    joint. Dimension = n_dofs * (1 + 2H): 20 for the quadruped with H = 2.
    """

    type: Literal["fourier"]
    harmonics: int = Field(2, ge=1, le=8, description="harmonics H per joint")
    # The tuning pass's winner (docs/results.md, "Tuning pass"; tests/sim/test_tuned_defaults.py)
    frequency_hz: float = Field(1.5, gt=0.0, le=5.0, description="base frequency f")

    def _dimension(self, n_dofs: int) -> int:
        return n_dofs * (1 + 2 * self.harmonics)

    def parameter_names(self, layout: Any) -> list[Parameter]:
        """Per joint: ``offset.<joint>``, then ``cos<k>.<joint>``, ``sin<k>.<joint>`` for
        k = 1..H (radians of joint angle: c_j h_j / 2 and a_jk h_j / H at +1)."""
        out: list[Parameter] = []
        for joint in joint_names(layout):
            out.append(Parameter(f"offset.{joint}", "rad"))
            for k in range(1, self.harmonics + 1):
                out += [Parameter(f"cos{k}.{joint}", "rad"), Parameter(f"sin{k}.{joint}", "rad")]
        return out


class CPGSpec(_ControllerBase):
    """EPFL coupled phase oscillators (report ch. 3.2), one per DoF, coupled along the body.

    Parameters (3 n_dofs; 2 n_dofs + 1 with ``shared_offset``: 9 for the quadruped): [frequency, amplitude_1..n,
    offset_1..n (or one offset), phase_2..n]:
    frequency f = freq_min + (p+1)/2 (freq_max - freq_min) shared by all oscillators;
    amplitude R_j = (p+1)/2 h_j; offset X_j = p offset_span h_j / 2; phase psi_j = p phase_span pi (psi_1 = 0),
    giving phase biases phi_ij = psi_j - psi_i on every coupling edge (so any gait of
    fixed phase lags is reachable). Dimension: 12 for the quadruped.
    """

    type: Literal["cpg"]
    # The tuning pass's winner (docs/results.md, "Tuning pass": the same procedure for every
    # controller, random search on tuning seeds disjoint from the comparison's; highest mean
    # held-out score wins): 1.5-3 Hz over 1-2.5, 0.2-2 (the range the report-era code had;
    # the report states none) and 0.5-3 Hz. Pinned by tests/sim/test_tuned_defaults.py.
    freq_min_hz: float = Field(1.5, gt=0.0, le=10.0, description="frequency at parameter -1 (Hz)")
    freq_max_hz: float = Field(3.0, gt=0.0, le=10.0, description="frequency at parameter +1 (Hz)")
    coupling_weight: float = Field(
        10.0, ge=0.0, le=100.0, description="w_ij on coupling edges (1/s)"
    )
    convergence_gain: float = Field(20.0, gt=0.0, le=200.0, description="a_r = a_x (1/s)")
    feedback_gain: float = Field(
        0.0, ge=0.0, le=10.0, description="a_phi of the sensory-feedback term (0 = off)"
    )
    # A phase is periodic but the optimiser's box is not: with psi = p pi, a lag of pi
    # (a leg in antiphase to the first) sits on the box's edge and a search cannot step
    # "through" it to -pi. A span of 2 maps [-1, 1] onto two periods, so every lag is
    # inside the box (twice). 1 = the report-era mapping, bit for bit.
    # The fast quadruped gaits press every leg down as far as the offset allows (X = -h/2,
    # experiments/fast-gaits.md); a span of 2 lets the offset reach the whole joint range.
    # 1 = the report-era mapping, bit for bit.
    offset_span: float = Field(
        1.0, ge=1.0, le=2.0, description="X_i = p * offset_span * h_i / 2 (1: half the range; 2: all of it)"
    )
    phase_span: float = Field(
        1.0, ge=1.0, le=2.0, description="psi_i = p * phase_span * pi (1: one period; 2: every lag interior)"
    )
    # The fastest quadruped gaits press every leg down (offsets near their bound,
    # experiments/fast-gaits.md), while most runs settle with some legs up and some down: each
    # offset is its own coordinate, and CMA-ES does not cross the box to flip one. One
    # shared offset makes the posture a single coordinate. False = one per DoF, bit for bit.
    shared_offset: bool = Field(
        False, description="one offset X for every joint (X_i = p offset_span h_i / 2 with one p)"
    )

    @model_validator(mode="after")
    def _freq_order(self) -> CPGSpec:
        if self.freq_min_hz >= self.freq_max_hz:
            raise ValueError("freq_min_hz must be smaller than freq_max_hz")
        return self

    def _dimension(self, n_dofs: int) -> int:
        return 1 + n_dofs + (1 if self.shared_offset else n_dofs) + (n_dofs - 1)

    def parameter_names(self, layout: Any) -> list[Parameter]:
        """``frequency`` (Hz), ``amplitude.<joint>``, ``offset.<joint>`` (or one ``offset``)
        and ``lag.<joint>`` for every joint but the first (radians; the first joint's phase
        is the reference, 0)."""
        joints = joint_names(layout)
        offsets = [Parameter("offset", "rad")] if self.shared_offset else named("offset", joints, "rad")
        return [
            Parameter("frequency", "Hz"),
            *named("amplitude", joints, "rad"),
            *offsets,
            *named("lag", joints[1:], "rad"),
        ]


class LSMSpec(_ControllerBase):
    """Echo-state reservoir (report ch. 3.3) with learned output weights.

    A fixed random reservoir of ``neurons`` tanh units (built from ``reservoir_seed``, so
    every worker builds the same one) runs tau dx/dt = -x + tanh(W_r x); joint angles are
    (pi/2) tanh(W_o x), clipped to the joint range. Parameters: W_o (n_dofs x neurons,
    row-major) = p * weight_scale. Dimension: 20 for the quadruped with 5 neurons.
    """

    type: Literal["lsm"]
    neurons: int = Field(5, ge=2, le=64, description="reservoir size N")
    spectral_radius: float = Field(
        1.5, gt=1.0, le=5.0, description="spectral radius of W_r (> 1 so the reservoir oscillates)"
    )
    # frequency_hz and weight_scale: the tuning pass's winner (docs/results.md, "Tuning pass")
    frequency_hz: float = Field(2.0, gt=0.0, le=5.0, description="target oscillation frequency")
    reservoir_seed: int = Field(0, ge=0, le=2**31 - 1)
    weight_scale: float = Field(2.0, gt=0.0, le=20.0, description="|W_o| for a parameter of 1")

    def _dimension(self, n_dofs: int) -> int:
        return n_dofs * self.neurons

    def parameter_names(self, layout: Any) -> list[Parameter]:
        """``weight.<joint>.n<k>``: the output weight from reservoir neuron k to the joint
        (row-major W_o; no unit)."""
        return [
            Parameter(f"weight.{joint}.n{k}") for joint in joint_names(layout) for k in range(self.neurons)
        ]


ControllerSpec = Annotated[FourierSpec | CPGSpec | LSMSpec, Field(discriminator="type")]
# modgait's own controllers; every installed one: ``sim.controllers.registry.controller_names()``
CONTROLLER_NAMES: tuple[str, ...] = ("fourier", "cpg", "lsm")
