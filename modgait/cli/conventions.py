"""The command line's conventions, applied to every command in one place:

- **Environment variables.** Every option can be set from the environment. Settings that
  mean the same thing in every command keep one name (`SHARED_ENVVARS`: MODGAIT_SERVER,
  MODGAIT_TOKEN, ...); every other option of `modgait CMD [SUB]` is read from
  ``MODGAIT_<CMD>[_<SUB>]_<FLAG>``, the long flag upper-cased with `-` -> `_`
  (`modgait worker --batch` <- MODGAIT_WORKER_BATCH, `modgait server --lease-s` <-
  MODGAIT_SERVER_LEASE_S). This is click's auto_envvar_prefix scheme, named after the flag
  rather than the Python parameter (click's own would make `--idle-exit` MODGAIT_WORKER_IDLE_EXIT_S),
  and written onto each option so that `--help` shows it.
- **One meaning per flag.** A renamed flag keeps its old spelling as a hidden alias
  (`RenamedOption`), so scripts keep working while the help shows only the new name.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import click

ENV_PREFIX = "MODGAIT"

# option (long flag) -> the one variable it is read from in every command that has it
SHARED_ENVVARS: dict[str, str] = {
    "--server": "MODGAIT_SERVER",
    "--token": "MODGAIT_TOKEN",
    "--store": "MODGAIT_STORE",
    "--data-dir": "MODGAIT_DATA_DIR",
    "--public-url": "MODGAIT_PUBLIC_URL",
    "--public-host": "MODGAIT_PUBLIC_HOST",
}


class RenamedOption(click.Option):
    """An option whose old spellings (`old=`) still parse but are not shown in --help."""

    def __init__(self, *args: Any, old: Sequence[str] = (), **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.old = tuple(old)

    def get_help_record(self, ctx: click.Context) -> tuple[str, str] | None:
        shown = self.opts
        self.opts = [o for o in shown if o not in self.old]
        try:
            return super().get_help_record(ctx)
        finally:
            self.opts = shown


def long_flag(option: click.Option) -> str | None:
    """The option's current long spelling (renamed-away spellings excluded)."""
    old = getattr(option, "old", ())
    longs = [o for o in option.opts if o.startswith("--") and o not in old]
    return longs[0] if longs else None


def envvar_for(path: Sequence[str], option: click.Option) -> str | None:
    """The variable `option` of the command at `path` (e.g. ["worker"]) is read from."""
    flag = long_flag(option)
    if flag is None:
        return None
    if flag in SHARED_ENVVARS:
        return SHARED_ENVVARS[flag]
    parts = [ENV_PREFIX, *path, flag[2:]]
    return "_".join(p.upper().replace("-", "_") for p in parts)


def apply_envvars(command: click.Command, path: Sequence[str]) -> None:
    """Give every option of `command` (and of its subcommands) without an explicit
    variable its MODGAIT_* name, and show the variables in --help. Idempotent."""
    for param in command.params:
        if not isinstance(param, click.Option) or not param.expose_value or param.hidden:
            continue
        if param.envvar is None:
            param.envvar = envvar_for(path, param)
        param.show_envvar = param.envvar is not None
    if isinstance(command, click.Group):
        for name, sub in command.commands.items():
            apply_envvars(sub, [*path, name])
