"""Controllers: specs (``spec``, pure pydantic) and stateful numpy instances.

Controllers are plugins (``sim.controllers.registry``; built-ins in
``sim.controllers.builtin``). ``make_controller(spec, params, layout, name=None)`` validates
the parameter vector (length, finiteness; values are clipped to [-1, 1]) and returns the
plugin's ``Controller``.
"""

from __future__ import annotations

from modgait.sim.controllers.base import Controller, check_params
from modgait.sim.controllers.cpg import CPGController
from modgait.sim.controllers.fourier import FourierController
from modgait.sim.controllers.lsm import LSMController
from modgait.sim.controllers.registry import ControllerPlugin, controller_names, make_controller
from modgait.sim.controllers.spec import (
    CONTROLLER_NAMES,
    ControllerSpec,
    CPGSpec,
    FourierSpec,
    LSMSpec,
)

__all__ = [
    "CONTROLLER_NAMES",
    "CPGController",
    "CPGSpec",
    "Controller",
    "ControllerPlugin",
    "ControllerSpec",
    "FourierController",
    "FourierSpec",
    "LSMController",
    "LSMSpec",
    "check_params",
    "controller_names",
    "make_controller",
]
