"""Lamarckian inheritance: a parent's learned parameter vector mapped onto a child's body.

A joint is the same joint in parent and child when its DoF has the same name, the path of
faces from the core plus the DoF's index (``Dof.name``, e.g. ``core/left/right#0``): a
mutation or crossover elsewhere in the tree leaves it in place. The child keeps the
parent's values for those joints and draws fresh values, uniform in [-1, 1], for its new
ones (in its DoF order, so the same generator gives the same vector).

Per controller (the layouts of ``sim.controllers.spec``):

* ``cpg`` ``[f, R_1..n, X_1..n (or one X), psi_2..n]``: f and a shared X are copied;
  R_j, X_j and psi_j per joint. The phases are relative to the first DoF (psi_1 = 0): if
  the child's first DoF is a joint of the parent's other than the parent's first, every
  inherited phase is shifted by that joint's phase (and wrapped into one period), so the
  inherited joints keep their phase lags to each other.
* ``fourier`` (offset then H cosine/sine pairs per DoF) and ``lsm`` (a row of output
  weights per DoF): each DoF's block is copied or drawn.

Amplitudes and offsets are fractions of each joint's range, so a hinge that became a
vertebra (its ``#0`` kept) inherits the same fraction of a smaller range.
"""

from __future__ import annotations

import numpy as np
from modgait.sim.controllers.spec import CPGSpec, FourierSpec, LSMSpec
from modgait.sim.robot.layout import RobotLayout


def _checked(
    spec: CPGSpec | FourierSpec | LSMSpec, layout: RobotLayout, params: np.ndarray
) -> np.ndarray:
    vec = np.asarray(params, dtype=float).reshape(-1)
    expected = spec.dimension(layout)
    if vec.shape[0] != expected:
        raise ValueError(f"parent params: expected {expected} values, got {vec.shape[0]}")
    if not np.all(np.isfinite(vec)):
        raise ValueError("parent params: not all finite")
    return np.clip(vec, -1.0, 1.0)


def shared_dofs(parent: RobotLayout, child: RobotLayout) -> list[int | None]:
    """For each child DoF, the index of the parent's DoF of the same name (or None)."""
    index = {dof.name: dof.index for dof in parent.dofs}
    return [index.get(dof.name) for dof in child.dofs]


def inherit_params(
    spec: CPGSpec | FourierSpec | LSMSpec,
    parent_layout: RobotLayout,
    parent_params: np.ndarray,
    child_layout: RobotLayout,
    rng: np.random.Generator,
) -> np.ndarray:
    """The child's starting parameter vector (length ``spec.dimension(child_layout)``)."""
    parent = _checked(spec, parent_layout, parent_params)
    match = shared_dofs(parent_layout, child_layout)
    if isinstance(spec, CPGSpec):
        return _inherit_cpg(spec, parent, parent_layout.n_dofs, match, rng)
    if isinstance(spec, FourierSpec | LSMSpec):
        block = spec.dimension(1)
        rows = [
            parent[j * block : (j + 1) * block] if j is not None else rng.uniform(-1.0, 1.0, block)
            for j in match
        ]
        return np.concatenate(rows)
    raise TypeError(f"no inheritance rule for a {type(spec).__name__}")


def _inherit_cpg(
    spec: CPGSpec,
    parent: np.ndarray,
    n_parent: int,
    match: list[int | None],
    rng: np.random.Generator,
) -> np.ndarray:
    n = len(match)
    k_parent = 1 if spec.shared_offset else n_parent
    amplitude = parent[1 : 1 + n_parent]
    offset = parent[1 + n_parent : 1 + n_parent + k_parent]
    phase = np.concatenate([[0.0], parent[1 + n_parent + k_parent :]])  # psi_1 = 0, in p units

    def fresh() -> float:
        return float(rng.uniform(-1.0, 1.0))

    r = [amplitude[j] if j is not None else fresh() for j in match]
    x = (
        [offset[0]]
        if spec.shared_offset
        else [offset[j] if j is not None else fresh() for j in match]
    )
    reference = match[0]
    psi: list[float] = []
    # psi = p * phase_span * pi is 2 pi periodic: one period is 2 / phase_span in p units
    period = 2.0 / spec.phase_span
    for j in match[1:]:
        if j is None:
            psi.append(fresh())
        elif reference is None or phase[reference] == 0.0:
            psi.append(float(phase[j]))  # same reference: the parent's value, bit for bit
        else:
            lag = phase[j] - phase[reference]
            psi.append(float((lag + period / 2.0) % period - period / 2.0))
    child = np.array([parent[0], *r, *x, *psi], dtype=float)
    assert len(child) == spec.dimension(n)
    return child
