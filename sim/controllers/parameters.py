"""Names of a controller's parameters: what each coordinate of the vector controls.

The vector stays positional on the wire (``params``: floats in [-1, 1]); these names label
it in exports, ``modgait runs show``, the dashboard and the API's run document. A
controller's spec may have ``parameter_names(layout)``, returning one entry per
coordinate, each a ``str`` or a ``Parameter`` (a name with the unit of the physical value
the coordinate maps to). A spec without it gets ``p0``, ``p1``, ... (as before names).

Joint names are the robot's DoF names (``sim.robot.layout.Dof.name``, e.g.
``core/left/right#0``: the faces followed from the core, then the DoF's index in its
module), so a name means the same joint on every worker and in every stored run.
Pure Python: the server computes names from a stored problem without pybullet.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

# Printable, no whitespace or quotes: a name is a table column and a CSV header cell. Long
# enough for a joint at the end of the deepest chain of modules a robot may have.
MAX_NAME_CHARS = 1000
_NAME = re.compile(rf"^[A-Za-z0-9_.:/#\[\]+-]{{1,{MAX_NAME_CHARS}}}$")


@dataclass(frozen=True)
class Parameter:
    """One coordinate of a parameter vector: its name and the unit of the physical value
    it maps to (None when it has none: a weight, a coefficient)."""

    name: str
    unit: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "unit": self.unit}


def positional(dimension: int) -> tuple[Parameter, ...]:
    """The fallback names ``p0..p{dimension-1}`` (no unit)."""
    return tuple(Parameter(f"p{i}") for i in range(dimension))


def joint_names(layout: Any) -> list[str]:
    """The DoF names of a layout, in parameter order (``layout.dofs``)."""
    return [dof.name for dof in layout.dofs]


def named(prefix: str, joints: Sequence[str], unit: str | None) -> list[Parameter]:
    """``prefix.<joint>`` for each joint, with one unit."""
    return [Parameter(f"{prefix}.{joint}", unit) for joint in joints]


def check_parameters(items: Any, dimension: int) -> tuple[Parameter, ...]:
    """A spec's ``parameter_names`` answer as ``Parameter``s. Raises ``ValueError`` when it
    is not one valid, distinct name per coordinate (a plugin bug: the problem is refused
    when it is created, so a stored run always had names that fit)."""
    if isinstance(items, str | bytes) or not isinstance(items, Sequence):
        raise ValueError("parameter_names(layout) must return a list of names")
    out: list[Parameter] = []
    for item in items:
        param = Parameter(item) if isinstance(item, str) else item
        if not isinstance(param, Parameter) or not isinstance(param.name, str):
            raise ValueError(f"parameter_names: {item!r} is neither a str nor a Parameter")
        if not _NAME.match(param.name):
            raise ValueError(
                f"parameter_names: {param.name[:200]!r} is not a valid name (1-{MAX_NAME_CHARS} "
                "letters, digits and _ . : / # [ ] + -)"
            )
        if param.unit is not None and (not isinstance(param.unit, str) or not 0 < len(param.unit) <= 20):
            raise ValueError(f"parameter_names: {param.name}: unit must be a short str or None")
        out.append(param)
    if len(out) != dimension:
        raise ValueError(f"parameter_names gave {len(out)} names for {dimension} parameters")
    seen: set[str] = set()
    for param in out:
        if param.name in seen:
            raise ValueError(f"parameter_names: {param.name!r} is given twice")
        seen.add(param.name)
    return tuple(out)


def parameters(spec: Any, layout: Any, dimension: int) -> tuple[Parameter, ...]:
    """The names of ``spec``'s parameters for ``layout``: its ``parameter_names(layout)``,
    checked, or ``p0..`` for a spec without one."""
    method = getattr(spec, "parameter_names", None)
    if not callable(method):
        return positional(dimension)
    return check_parameters(method(layout), dimension)
