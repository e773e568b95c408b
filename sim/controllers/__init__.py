"""Controllers: specs (``spec``, pure pydantic) and stateful numpy instances.

``make_controller(spec, params, layout)`` validates the parameter vector (length,
finiteness; values are clipped to [-1, 1]) and returns a ``Controller``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim.controllers.base import Controller, check_params
from sim.controllers.cpg import CPGController
from sim.controllers.fourier import FourierController
from sim.controllers.lsm import LSMController
from sim.controllers.spec import CONTROLLER_NAMES, ControllerSpec, CPGSpec, FourierSpec, LSMSpec
from sim.robot.layout import RobotLayout

__all__ = [
    "CONTROLLER_NAMES",
    "CPGController",
    "CPGSpec",
    "Controller",
    "ControllerSpec",
    "FourierController",
    "FourierSpec",
    "LSMController",
    "LSMSpec",
    "check_params",
    "make_controller",
]


def make_controller(
    spec: FourierSpec | CPGSpec | LSMSpec, params: Sequence[float] | np.ndarray, layout: RobotLayout
) -> Controller:
    vec = check_params(np.asarray(params, dtype=float), spec.dimension(layout.n_dofs))
    lower, upper = layout.joint_ranges()
    if isinstance(spec, FourierSpec):
        return FourierController(spec, vec, lower, upper)
    if isinstance(spec, CPGSpec):
        return CPGController(spec, vec, lower, upper, layout.edges)
    return LSMController(spec, vec, lower, upper)
