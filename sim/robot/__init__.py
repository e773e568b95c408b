"""Robot bodies: the module tree (``spec``), its placement and checks (``layout``), a
programmatic ``Builder`` and the presets. No physics here."""

from modgait.sim.robot.builder import Builder
from modgait.sim.robot.layout import Dof, PlacedModule, RobotError, RobotLayout, build_layout
from modgait.sim.robot.presets import PRESET_HELP, PRESET_MODELS, PRESET_NAMES, RobotSpec
from modgait.sim.robot.spec import ModuleSpec

__all__ = [
    "PRESET_HELP",
    "PRESET_MODELS",
    "PRESET_NAMES",
    "Builder",
    "Dof",
    "ModuleSpec",
    "PlacedModule",
    "RobotError",
    "RobotLayout",
    "RobotSpec",
    "build_layout",
]
