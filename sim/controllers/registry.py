"""Controller plugins: the ``controller`` of a problem, looked up in the entry-point group
``modgait.controllers`` (``sim.plugins``), built-ins included (``sim.controllers.builtin``).

A controller plugin object has:

* ``options_model``: the *spec*, a pydantic model of the controller's options (unknown keys
  should be refused: ``extra="forbid"``). Its instances have ``dimension(layout) -> int``,
  the parameter count for a robot (``sim.robot.layout.RobotLayout``: ``n_dofs``, ``dofs``
  with joint ranges, coupling ``edges``). The problem JSON is ``{"type": NAME, **options}``.
  Optionally ``parameter_names(layout)``: one name per parameter (a ``str`` or a
  ``sim.controllers.parameters.Parameter`` with a unit); without it they are ``p0..``.
* ``make(spec, params, layout)`` -> a stateful controller (``sim.controllers.base.Controller``:
  ``initial_targets()``, ``step(dt, qd)``, ``plan_targets(periods)``, ``n_dofs``,
  ``uses_feedback``), ``params`` already checked (length ``dimension``, finite, clipped to
  [-1, 1]). It must be deterministic in (spec, params, layout): every worker builds it anew.

The spec module is loaded by the server (to validate a problem and compute its dimension):
keep physics out of it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from modgait.sim.controllers.base import Controller, check_params
from modgait.sim.controllers.parameters import Parameter, parameters
from modgait.sim.plugins import PluginError, PluginOptionsError, controllers
from modgait.sim.robot.layout import RobotLayout
from pydantic import BaseModel


@dataclass(frozen=True)
class ControllerPlugin:
    """A ready-made controller plugin object (any object with these attributes will do)."""

    options_model: type[BaseModel]
    make: Callable[[Any, np.ndarray, RobotLayout], Controller]
    summary: str = ""


def controller_names() -> list[str]:
    return controllers.names()


def parse_spec(data: Mapping[str, Any]) -> tuple[str, BaseModel]:
    """``{"type": NAME, **options}`` -> (NAME, the plugin's validated spec).

    Raises ``PluginError`` (a ``ValueError``) naming the installed controllers for an
    unknown type, or every offending option."""
    if not isinstance(data, Mapping):
        raise PluginOptionsError(
            "controller must be an object with a 'type'", kind="controller", name="?"
        )
    name = data.get("type")
    if not isinstance(name, str):
        installed = controllers.names()
        raise PluginError(
            f"controller needs a 'type': one of {', '.join(installed)}",
            kind="controller",
            name=str(name),
            installed=installed,
        )
    model = controllers.options_model(name)
    if model is None:
        raise PluginError(
            f"controller {name!r} has no options_model (a controller plugin must give its spec)",
            kind="controller",
            name=name,
        )
    # the built-in specs carry their own ``type`` field; a plugin's model need not
    options = dict(data) if "type" in model.model_fields else {k: v for k, v in data.items() if k != "type"}
    spec = controllers.validate_options(name, options)
    if not callable(getattr(spec, "dimension", None)):
        raise PluginError(
            f"controller {name!r}: its spec has no dimension(layout) method",
            kind="controller",
            name=name,
        )
    return name, spec


def dump_spec(name: str, spec: BaseModel) -> dict[str, Any]:
    """The normalised problem JSON of a controller: ``{"type": NAME, **options}``."""
    return {"type": name, **{k: v for k, v in spec.model_dump(mode="json").items() if k != "type"}}


def dimension(spec: Any, layout: RobotLayout) -> int:
    value = spec.dimension(layout)
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"controller dimension must be a positive integer, got {value!r}")
    return int(value)


def parameter_names(spec: Any, layout: RobotLayout) -> tuple[Parameter, ...]:
    """The spec's names for its parameters on this robot (``p0..`` when it gives none).
    Raises ``ValueError`` when the spec's names do not fit its dimension."""
    return parameters(spec, layout, dimension(spec, layout))


def make_controller(
    spec: Any, params: Sequence[float] | np.ndarray, layout: RobotLayout, name: str | None = None
) -> Controller:
    """The stateful controller of a spec (``name``: its plugin; default the spec's ``type``).

    Validates the parameter vector (length, finiteness; values clipped to [-1, 1])."""
    name = name or getattr(spec, "type", None)
    if not isinstance(name, str):
        raise ValueError("make_controller needs the controller's plugin name")
    vec = check_params(np.asarray(params, dtype=float), dimension(spec, layout))
    return controllers.load(name).make(spec, vec, layout)
