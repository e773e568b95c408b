"""The built-in controllers as plugin objects, registered through modgait's own entry points
(``[project.entry-points."modgait.controllers"]``) like any plugin package's. The stateful
controllers are imported only when one is made (this module is loaded by the server)."""

from __future__ import annotations

from typing import Any

import numpy as np
from modgait.sim.controllers.registry import ControllerPlugin
from modgait.sim.controllers.spec import CPGSpec, FourierSpec, LSMSpec
from modgait.sim.robot.layout import RobotLayout


def _fourier(spec: FourierSpec, params: np.ndarray, layout: RobotLayout) -> Any:
    from modgait.sim.controllers.fourier import FourierController

    return FourierController(spec, params, *layout.joint_ranges())


def _cpg(spec: CPGSpec, params: np.ndarray, layout: RobotLayout) -> Any:
    from modgait.sim.controllers.cpg import CPGController

    return CPGController(spec, params, *layout.joint_ranges(), layout.edges)


def _lsm(spec: LSMSpec, params: np.ndarray, layout: RobotLayout) -> Any:
    from modgait.sim.controllers.lsm import LSMController

    return LSMController(spec, params, *layout.joint_ranges())


fourier = ControllerPlugin(FourierSpec, _fourier, "Truncated Fourier series per joint.")
cpg = ControllerPlugin(CPGSpec, _cpg, "Coupled phase oscillators (EPFL CPG), optional feedback.")
lsm = ControllerPlugin(LSMSpec, _lsm, "Echo-state reservoir with learned output weights.")
