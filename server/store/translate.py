"""Driver errors become ``StoreUnavailable`` at each backend's edge (a class decorator)."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any, TypeVar, cast

from .errors import StoreError, StoreFull, StoreUnavailable, is_disk_full

F = TypeVar("F", bound=Callable[..., Any])


def translate_errors(
    driver_errors: tuple[type[BaseException], ...], bugs: tuple[type[BaseException], ...] = ()
) -> Callable[[type], type]:
    """Class decorator: every public method turns ``driver_errors`` into ``StoreUnavailable``,
    except ``bugs`` (e.g. a constraint violation: our mistake, not an outage; it stays a 500).

    Generators are wrapped too, so a failure while streaming an export is translated.
    Our own ``StoreError``\\ s pass through untouched.
    """

    def unavailable(exc: BaseException) -> StoreUnavailable:
        if is_disk_full(exc):
            return StoreFull(f"store full: {type(exc).__name__}: {str(exc)[:200]}")
        return StoreUnavailable(f"store unavailable: {type(exc).__name__}")

    def wrap(fn: F) -> F:
        if inspect.isgeneratorfunction(fn):

            @functools.wraps(fn)
            def gen_wrapper(*args: Any, **kwargs: Any) -> Any:
                try:
                    yield from fn(*args, **kwargs)
                except (StoreError, *bugs):
                    raise
                except driver_errors as exc:
                    raise unavailable(exc) from exc

            return cast(F, gen_wrapper)

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except (StoreError, *bugs):
                raise
            except driver_errors as exc:
                raise unavailable(exc) from exc

        return cast(F, wrapper)

    def decorate(cls: type) -> type:
        for name in dir(cls):
            if name.startswith("_"):
                continue
            attr = inspect.getattr_static(cls, name)
            if inspect.isfunction(attr):
                setattr(cls, name, wrap(attr))
        return cls

    return decorate
