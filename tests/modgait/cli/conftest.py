"""Shared by the CLI's Ctrl-C tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest


class _Drops:
    """Raises in its finaliser, as a Ctrl-C handler does when the signal lands in one
    (importlib's module-lock callback, for one): Python drops the exception."""

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc

    def __del__(self) -> None:
        raise self.exc


@pytest.fixture
def drop_in_finaliser() -> Callable[[BaseException], None]:
    """Raise `exc` where Python drops it: inside a finaliser, run at once."""

    def drop(exc: BaseException) -> None:
        _Drops(exc)  # collected at once

    return drop
