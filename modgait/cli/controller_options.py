"""Click options generated from the controllers' specs: one flag per field of every installed
controller's options model (built-ins and plugin packages alike), so a plugin's controller gets
flags and no default in the help can drift from the spec.

A field ``freq_min_hz`` of the controller ``cpg`` is ``--cpg-freq-min-hz``: the controller's
name in front keeps two controllers' fields (or a plugin's field and a command's own option)
from claiming one flag. The flag's type, range, help and default are the field's; a boolean
field is an on/off pair (``--cpg-shared-offset / --cpg-no-shared-offset``); a field of any
other type takes JSON. The flags spelled before they were generated (``--frequency``,
``--freq-range``, ...) still work and say which flag replaces them.
"""

from __future__ import annotations

import enum
import json
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import click
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from modgait.sim.plugins import PluginError, controllers
from modgait.sim.problem import NEW_PROBLEM_CONTROLLER

# the click parameter names of the generated flags start with this, so they cannot meet a
# command's own keyword arguments
KEY_PREFIX = "controller__"


@dataclass(frozen=True)
class ControllerFlag:
    """One generated flag: which controller's field it sets."""

    controller: str
    field: str
    flag: str  # "--cpg-freq-min-hz"
    key: str  # the click parameter name, KEY_PREFIX + ...


@dataclass(frozen=True)
class DeprecatedFlag:
    """A flag written by hand before the generated ones: what it sets, per controller."""

    flag: str
    key: str
    fields: dict[str, tuple[str, ...]]  # controller -> the fields its value sets (in order)
    metavar: str = "VALUE"


# The hand-written flags of earlier releases, kept for users' scripts (each says what replaces it).
DEPRECATED_FLAGS: tuple[DeprecatedFlag, ...] = (
    DeprecatedFlag("--harmonics", "harmonics", {"fourier": ("harmonics",)}),
    DeprecatedFlag("--frequency", "frequency", {"fourier": ("frequency_hz",), "lsm": ("frequency_hz",)}),
    DeprecatedFlag("--neurons", "neurons", {"lsm": ("neurons",)}),
    DeprecatedFlag("--reservoir-seed", "reservoir_seed", {"lsm": ("reservoir_seed",)}),
    DeprecatedFlag("--feedback-gain", "feedback_gain", {"cpg": ("feedback_gain",)}),
    DeprecatedFlag("--freq-range", "freq_range", {"cpg": ("freq_min_hz", "freq_max_hz")}, "MIN,MAX"),
    DeprecatedFlag("--offset-span", "offset_span", {"cpg": ("offset_span",)}),
)


def flag_name(controller: str, field: str) -> str:
    return f"--{controller}-{field}".replace("_", "-")


def _key(controller: str, field: str) -> str:
    return KEY_PREFIX + f"{controller}__{field}".replace("-", "_")


# pydantic keeps Field(ge=..., lt=...) as metadata objects with these attributes
_BOUNDS = {"ge": ("min", False), "gt": ("min", True), "le": ("max", False), "lt": ("max", True)}


def _bounds(field: FieldInfo) -> dict[str, Any]:
    """A numeric field's ge/gt/le/lt as click range arguments."""
    out: dict[str, Any] = {}
    for item in field.metadata:
        for attr, (side, is_open) in _BOUNDS.items():
            value = getattr(item, attr, None)
            if value is not None:
                out[side], out[f"{side}_open"] = value, is_open
    return out


def json_or_text(raw: str) -> Any:
    """A command-line value read as JSON when it parses (numbers, true, lists), as the
    plain string otherwise."""
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


class JsonValue(click.ParamType):
    """A value read by ``json_or_text``: for fields of types click has no name for; the spec
    validates it."""

    name = "json"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        return json_or_text(value) if isinstance(value, str) else value


def _click_type(field: FieldInfo) -> click.ParamType:
    annotation = field.annotation
    if annotation is int:
        return click.IntRange(**_bounds(field)) if _bounds(field) else click.INT
    if annotation is float:
        return click.FloatRange(**_bounds(field)) if _bounds(field) else click.FLOAT
    if annotation is str:
        return click.STRING
    if typing.get_origin(annotation) is typing.Literal and all(isinstance(a, str) for a in typing.get_args(annotation)):
        return click.Choice(typing.get_args(annotation))
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return click.Choice([str(member.value) for member in annotation])
    return JsonValue()


def _shown(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, enum.Enum):
        return str(value.value)
    return json.dumps(value) if isinstance(value, list | dict) else str(value)


def default_text(controller: str, name: str, field: FieldInfo) -> str:
    """The default as the help shows it: the spec's, and a new problem's where that differs
    (``sim.problem.NEW_PROBLEM_CONTROLLER``)."""
    default = field.get_default(call_default_factory=True)
    spec = "required" if default is PydanticUndefined else _shown(default)
    new = NEW_PROBLEM_CONTROLLER.get(controller, {})
    if name in new and _shown(new[name]) != spec:
        return f"{_shown(new[name])}; absent from a stored problem: {spec}"
    return spec


def _help(controller: str, name: str, field: FieldInfo) -> str:
    what = (field.description or name.replace("_", " ")).rstrip(".")
    return f"{controller}: {what} [{default_text(controller, name, field)}]."


def controller_specs() -> dict[str, type[BaseModel]]:
    """Every installed controller with an options model, by name. A plugin that fails to load
    gets no flags (``--controller-option`` still reaches it, and ``modgait plugins`` says what
    is wrong with it): a broken package must not take every command down."""
    out: dict[str, type[BaseModel]] = {}
    for name in controllers.names():
        try:
            model = controllers.options_model(name)
        except PluginError:
            continue
        if isinstance(model, type) and issubclass(model, BaseModel):
            out[name] = model
    return out


def generated_flags(specs: dict[str, type[BaseModel]], taken: set[str]) -> list[tuple[ControllerFlag, FieldInfo]]:
    """The flag of every spec field but ``type``, leaving out any whose spelling ``taken``
    (the other problem options) already holds."""
    out = []
    for controller, model in specs.items():
        for name, field in model.model_fields.items():
            flag = ControllerFlag(controller, name, flag_name(controller, name), _key(controller, name))
            if name != "type" and flag.flag not in taken:
                out.append((flag, field))
    return out


def _option(flag: ControllerFlag, field: FieldInfo) -> Callable[[Any], Any]:
    if field.annotation is bool:
        off = f"--{flag.controller}-no-{flag.field}".replace("_", "-")
        return click.option(f"{flag.flag}/{off}", flag.key, default=None, help=_help(flag.controller, flag.field, field))
    return click.option(flag.flag, flag.key, type=_click_type(field), default=None,
                        help=_help(flag.controller, flag.field, field))


def _deprecated_option(old: DeprecatedFlag) -> Callable[[Any], Any]:
    return click.option(old.flag, old.key, default=None, hidden=True, metavar=old.metavar)


class ControllerOptions:
    """The generated flags of the installed controllers, their click options and how their
    values become a controller's fields. ``taken``: the spellings of the other problem options,
    which a generated flag must not claim."""

    def __init__(self, specs: dict[str, type[BaseModel]], taken: set[str]) -> None:
        self.specs = specs
        self.flags = generated_flags(specs, taken | {old.flag for old in DEPRECATED_FLAGS})
        self.keys: tuple[str, ...] = tuple(flag.key for flag, _ in self.flags) + tuple(
            old.key for old in DEPRECATED_FLAGS)
        self.options: list[Callable[[Any], Any]] = [_option(flag, field) for flag, field in self.flags] + [
            _deprecated_option(old) for old in DEPRECATED_FLAGS]

    def _deprecated_values(self, old: DeprecatedFlag, controller: str, raw: str) -> dict[str, Any]:
        fields = old.fields.get(controller)
        if fields is None:
            raise click.UsageError(f"{old.flag} does not apply to the {controller} controller")
        parts = raw.split(",") if len(fields) > 1 else [raw]
        if len(parts) != len(fields):
            raise click.BadParameter(f"give {old.metavar}, e.g. 1.5,3", param_hint=old.flag)
        model = self.specs[controller]
        # read as the flag that replaces it reads its value: the same type and range
        values = [_click_type(model.model_fields[f]).convert(part.strip(), None, None)
                  for f, part in zip(fields, parts, strict=True)]
        instead = " ".join(f"{flag_name(controller, f)} {part.strip()}" for f, part in zip(fields, parts, strict=True))
        click.echo(f"modgait: {old.flag} is deprecated; use {instead}", err=True)
        return dict(zip(fields, values, strict=True))

    def values(self, controller: str, kw: dict[str, Any]) -> dict[str, Any]:
        """The controller's fields set by its flags (generated or deprecated) in a command's
        keyword arguments; a usage error for a flag of another controller."""
        out: dict[str, Any] = {}
        for old in DEPRECATED_FLAGS:
            if kw.get(old.key) is not None:
                try:
                    out.update(self._deprecated_values(old, controller, str(kw[old.key])))
                except click.BadParameter as exc:
                    exc.param_hint = exc.param_hint or old.flag
                    raise
        for flag, _ in self.flags:
            if kw.get(flag.key) is None:
                continue
            if flag.controller != controller:
                raise click.UsageError(f"{flag.flag} is an option of the {flag.controller} controller, "
                                       f"not of {controller} (use --controller {flag.controller})")
            out[flag.field] = kw[flag.key]
        return out

    def flag_of_key(self, key: str) -> str:
        """The spelling of a generated flag from its parameter name (other keys: --key)."""
        for flag, _ in self.flags:
            if flag.key == key:
                return flag.flag
        return f"--{key.replace('_', '-')}"
