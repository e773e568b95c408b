"""Plugin registries: optimisers, controllers and objectives found through entry points.

Built-ins and third-party packages register the same way, with entry points in their
``pyproject.toml`` (see ``examples/modgait-example-plugins``)::

    [project.entry-points."modgait.optimisers"]
    my-search = "my_lab.search:plugin"

An entry point names a *plugin object*: anything with the attributes its kind's contract
asks for (a module, a class or an instance). Every kind may have ``options_model``, a
pydantic model of the plugin's options (unknown keys refused), or None for "any JSON
object, as given". The kinds' contracts:

* ``modgait.optimisers``: ``make(dimension, seed, options)`` -> an ask/tell optimiser
  (``ask()``, ``tell(vectors, fitnesses)``, ``done``, ``best``; see
  ``taskmanager.optimisers.base``), ``options`` being the validated options model (or the
  dict). Same seed + same fitnesses must give the same asks: resume replays a run's history
  through a fresh instance.
* ``modgait.controllers``: ``options_model`` (the spec; its instances have
  ``dimension(layout)``) and ``make(spec, params, layout)`` -> a stateful controller
  (``sim.controllers.base.Controller``); see ``sim.controllers.registry``.
* ``modgait.objectives``: ``fitness(record, options)`` -> float, from what a trial recorded
  (``sim.objectives.TrialRecord``); see ``sim.objectives``.

Loading a plugin object imports its module, and the server loads every plugin a run names
to validate its options: a plugin module should import only what its options model needs
at import time and the heavy parts (physics, a third-party optimiser library) inside
``make``/``fitness``.

The registries live in ``sim`` (not in ``taskmanager``) because sim is the lowest layer
that every user of a registry may import: the server (validation), the task manager
(optimisers), the workers (what they advertise) and sim itself (controllers, objectives).
This module imports nothing of ours but ``sim.strict``, and no physics.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, PackageNotFoundError, entry_points, version
from typing import Any

from modgait.sim.strict import integral_floats
from pydantic import BaseModel, ValidationError

OPTIMISERS_GROUP = "modgait.optimisers"
CONTROLLERS_GROUP = "modgait.controllers"
OBJECTIVES_GROUP = "modgait.objectives"


class PluginError(ValueError):
    """A plugin that cannot be used: unknown name, broken package or invalid options.

    ``kind`` is "optimiser" / "controller" / "objective"; ``name`` the plugin's name;
    ``installed`` the names this process knows; ``details`` lists ``{"loc", "msg"}``.
    """

    def __init__(
        self,
        message: str,
        *,
        kind: str,
        name: str,
        installed: list[str] | None = None,
        details: list[dict[str, str]] | None = None,
    ) -> None:
        super().__init__(message)
        self.kind = kind
        self.name = name
        self.installed = installed or []
        self.details = details or []


class UnknownPlugin(PluginError):
    """No installed package registers this name."""


class PluginOptionsError(PluginError):
    """The options do not validate against the plugin's options model."""


@dataclass(frozen=True)
class PluginInfo:
    """Where a plugin comes from: its entry point and the package that declares it."""

    kind: str
    name: str
    target: str  # "module:attribute"
    package: str | None
    version: str | None

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "package": self.package, "version": self.version}


@dataclass(frozen=True)
class OptimiserPlugin:
    """A ready-made optimiser plugin object (any object with these attributes will do)."""

    make: Any  # (dimension: int, seed: int, options) -> ask/tell optimiser
    options_model: type[BaseModel] | None = None
    summary: str = ""
    # a multi-objective optimiser: told one value per objective of each vector, for a run
    # of 2-3 objectives; its options model has an ``objectives`` count the server fills in
    multi_objective: bool = False


def package_version(package: str) -> str | None:
    """Installed version of a distribution, read from its metadata (never imported)."""
    try:
        return version(package)
    except PackageNotFoundError:
        return None


# A name nobody registers makes the registry look at the installed packages again (a
# package installed after the process started is found), at most this often (seconds).
RESCAN_INTERVAL_S = 2.0


class Registry:
    """The plugins of one entry-point group, loaded on first use and cached.

    Names are unique: two packages declaring the same name make that name unusable (the
    error names both), since which one ran would otherwise depend on install order.

    A package installed while the process runs is found (an unknown name rescans the
    entry points). A plugin already loaded keeps the code it was loaded with: Python
    cannot reliably re-import a package, so after an upgrade the process must be restarted;
    ``stale()`` says which loaded plugins' packages changed version since.
    """

    def __init__(self, kind: str, group: str) -> None:
        self.kind = kind
        self.group = group
        self._lock = threading.Lock()
        self._points: dict[str, list[EntryPoint]] | None = None
        self._loaded: dict[str, Any] = {}
        self._loaded_from: dict[str, tuple[str | None, str | None]] = {}  # name -> (package, version)
        self._scanned_at = 0.0

    def refresh(self) -> None:
        """Forget what was found (after installing a package into a running process)."""
        with self._lock:
            self._points = None
            self._loaded = {}
            self._loaded_from = {}

    def _entry_points(self) -> dict[str, list[EntryPoint]]:
        with self._lock:
            if self._points is None:
                points: dict[str, list[EntryPoint]] = {}
                for ep in entry_points(group=self.group):
                    same = points.setdefault(ep.name, [])
                    if all(other.value != ep.value for other in same):  # a dist seen twice
                        same.append(ep)
                self._points = points
                self._scanned_at = time.monotonic()
            return self._points

    def _rescan(self) -> bool:
        """Look at the installed packages again (keeping what is loaded); False when the
        last look was under RESCAN_INTERVAL_S ago."""
        with self._lock:
            if time.monotonic() - self._scanned_at < RESCAN_INTERVAL_S:
                return False
            self._points = None
        return True

    def names(self) -> list[str]:
        """Names of the installed plugins, sorted."""
        return sorted(self._entry_points())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self._entry_points()

    def _entry_point(self, name: str) -> EntryPoint:
        points = self._entry_points().get(name) if isinstance(name, str) else None
        if not points and isinstance(name, str) and self._rescan():  # installed since?
            points = self._entry_points().get(name)
        if not points:
            installed = self.names()
            raise UnknownPlugin(
                f"unknown {self.kind} {name!r}: installed {self.kind}s are "
                f"{', '.join(installed) or '(none)'} (a plugin package registers more under "
                f"the entry-point group {self.group!r})",
                kind=self.kind,
                name=str(name),
                installed=installed,
            )
        if len(points) > 1:
            where = " and ".join(f"{_dist_name(ep) or '?'} ({ep.value})" for ep in points)
            raise PluginError(
                f"{self.kind} {name!r} is registered by more than one package: {where}; "
                "uninstall one of them",
                kind=self.kind,
                name=name,
                installed=self.names(),
            )
        return points[0]

    def load(self, name: str) -> Any:
        """The plugin object of ``name``. Raises ``UnknownPlugin`` / ``PluginError``."""
        with self._lock:
            if name in self._loaded:
                return self._loaded[name]
        ep = self._entry_point(name)
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plugin must not take the process down
            raise PluginError(
                f"{self.kind} {name!r} ({ep.value}, package {_dist_name(ep) or '?'}) failed "
                f"to load: {type(exc).__name__}: {exc}",
                kind=self.kind,
                name=name,
                installed=self.names(),
            ) from exc
        dist = _dist_name(ep)
        with self._lock:
            self._loaded[name] = obj
            self._loaded_from[name] = (dist, package_version(dist) if dist else None)
        return obj

    def stale(self, process: str = "this process") -> list[str]:
        """One sentence per loaded plugin whose package's installed version is not the one
        this process loaded (upgraded since): it runs the old code until a restart."""
        with self._lock:
            loaded = dict(self._loaded_from)
        out = []
        for name, (dist, was) in sorted(loaded.items()):
            now = package_version(dist) if dist else None
            if dist and now != was:
                out.append(
                    f"{self.kind} {name!r} was loaded from {dist} {was or '?'}, but {dist} "
                    f"{now or '(uninstalled)'} is installed now: restart {process} to load it"
                )
        return out

    def info(self, name: str) -> PluginInfo:
        ep = self._entry_point(name)
        dist = _dist_name(ep)
        ver = getattr(getattr(ep, "dist", None), "version", None) or (
            package_version(dist) if dist else None
        )
        return PluginInfo(self.kind, name, ep.value, dist, ver)

    def options_model(self, name: str) -> type[BaseModel] | None:
        return getattr(self.load(name), "options_model", None)

    def validate_options(
        self, name: str, options: Mapping[str, Any] | None, *, dimension: int | None = None
    ) -> Any:
        """``options`` validated by the plugin's options model: the model instance, or the
        dict itself for a plugin without one. Always strict, as the problem and the HTTP
        document are: no strings or booleans for numbers, 32.0 is 32 (``sim.strict``).
        ``dimension`` (the run's, when known) is handed to the model as validation context
        ``{"dimension": n}``, for options that depend on it (cma-es's ``x0``).
        Raises ``PluginOptionsError`` naming every offending option, ``UnknownPlugin`` for
        a name nobody registers."""
        model = self.options_model(name)
        if options is None:
            options = {}
        if not isinstance(options, Mapping):
            raise PluginOptionsError(
                f"{name}: options must be an object, got {type(options).__name__}",
                kind=self.kind,
                name=name,
                details=[{"loc": "options", "msg": "not an object"}],
            )
        if model is None:
            return dict(options)
        try:
            context = None if dimension is None else {"dimension": dimension}
            return model.model_validate(integral_floats(dict(options)), strict=True, context=context)
        except ValidationError as exc:
            details = []
            for err in exc.errors(include_url=False, include_input=False, include_context=False):
                where = ".".join(str(p) for p in err["loc"]) or "options"
                msg = "unknown option" if err["type"] == "extra_forbidden" else err["msg"]
                details.append({"loc": where, "msg": msg.removeprefix("Value error, ")})
            text = "; ".join(f"option {d['loc']!r}: {d['msg']}" for d in details[:5])
            if len(details) > 5:
                text += f"; and {len(details) - 5} more"
            raise PluginOptionsError(
                f"{name}: {text}", kind=self.kind, name=name, details=details
            ) from None

    def resolved_options(
        self, name: str, options: Mapping[str, Any] | None, *, dimension: int | None = None
    ) -> dict[str, Any]:
        """Validated options with every default filled in, as JSON (what a run stores, so
        it replays the same after a plugin's default changes)."""
        validated = self.validate_options(name, options, dimension=dimension)
        if isinstance(validated, BaseModel):
            return validated.model_dump(mode="json")
        return validated

    def options_schema(self, name: str) -> dict[str, Any]:
        model = self.options_model(name)
        return model.model_json_schema() if model is not None else {"type": "object"}

    def summary(self, name: str) -> str:
        obj = self.load(name)
        text = getattr(obj, "summary", None) or getattr(obj, "__doc__", None) or ""
        return text.strip().splitlines()[0] if text.strip() else ""


def _dist_name(ep: EntryPoint) -> str | None:
    dist = getattr(ep, "dist", None)
    return getattr(dist, "name", None) if dist is not None else None


optimisers = Registry("optimiser", OPTIMISERS_GROUP)
controllers = Registry("controller", CONTROLLERS_GROUP)
objectives = Registry("objective", OBJECTIVES_GROUP)
REGISTRIES: dict[str, Registry] = {
    "optimiser": optimisers,
    "controller": controllers,
    "objective": objectives,
}


def stale_plugins(process: str = "this process") -> list[str]:
    """``Registry.stale`` of every kind: the loaded plugins upgraded since they were loaded."""
    return [line for registry in REGISTRIES.values() for line in registry.stale(process)]


def runnable(kinds: tuple[str, ...] = ("controller", "objective")) -> list[str]:
    """``"kind:name"`` of every plugin of ``kinds`` that loads here: what a worker can run
    (it advertises them when it claims; a broken plugin is not advertised)."""
    out = []
    for kind in kinds:
        registry = REGISTRIES[kind]
        for name in registry.names():
            try:
                registry.load(name)
            except PluginError:
                continue
            out.append(f"{kind}:{name}")
    return out


def installed() -> dict[str, list[str]]:
    """Every installed plugin name by kind (what a worker advertises, what errors list)."""
    return {kind + "s": reg.names() for kind, reg in REGISTRIES.items()}
