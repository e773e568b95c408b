"""Robot bodies: the module tree (``spec``), its placement and checks (``layout``), a
programmatic ``Builder`` and the presets. No physics here."""

from sim.robot.builder import Builder
from sim.robot.layout import Dof, PlacedModule, RobotError, RobotLayout, build_layout
from sim.robot.presets import PRESET_HELP, PRESET_MODELS, PRESET_NAMES, RobotSpec
from sim.robot.spec import ModuleSpec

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
