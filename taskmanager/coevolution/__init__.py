"""Outer loops over robot bodies (issue 34): MAP-Elites and a body GA, pure ask/tell.

    from modgait.taskmanager.coevolution import MapElites, restore
    loop = MapElites(seed=7)
    bodies = loop.ask()
    loop.tell(bodies, [score(b) for b in bodies])
    loop = restore(json.loads(json.dumps(loop.to_state())))   # the identical loop

The bodies are ``sim.robot.genome``'s trees; learning each body's brain (the inner loop)
on the service is ``taskmanager.coevolution.driver``'s (``modgait coevolve``;
docs/coevolution.md).
"""

from __future__ import annotations

from typing import Any

from .archive import MapElites, MapElitesOptions
from .base import BodyLoop, BodyLoopOptions, LoopStateError, Scored
from .body_ga import BodyGA, BodyGAOptions

LOOPS: dict[str, type[BodyLoop]] = {MapElites.name: MapElites, BodyGA.name: BodyGA}


def restore(state: dict[str, Any]) -> BodyLoop:
    """The loop ``state`` (from ``to_state()``) describes, ready to continue."""
    name = state.get("algorithm") if isinstance(state, dict) else None
    if name not in LOOPS:
        raise LoopStateError(f"algorithm: {name!r} is not one of {', '.join(LOOPS)}")
    return LOOPS[name].from_state(state)


__all__ = [
    "LOOPS",
    "BodyGA",
    "BodyGAOptions",
    "BodyLoop",
    "BodyLoopOptions",
    "LoopStateError",
    "MapElites",
    "MapElitesOptions",
    "Scored",
    "restore",
]
