"""The `modgait` command line: one group, one module per family of subcommands.

Subcommand modules are imported lazily so that `modgait --help` stays fast and
`modgait server` never imports pybullet.
"""

from __future__ import annotations

import importlib
import importlib.util

import click

from modgait.cli.conventions import ENV_PREFIX, apply_envvars
from modgait.cli.interrupts import interrupts_kept

# subcommand name -> (module, attribute, one-line help shown by `modgait --help`)
_COMMANDS: dict[str, tuple[str, str, str]] = {
    "server": ("modgait.cli.server_cmd", "server", "Run the task server (Flask API + dashboard)."),
    "worker": ("modgait.cli.worker_cmd", "worker", "Run worker processes that simulate trials."),
    "optimise": ("modgait.cli.optimise_cmd", "optimise", "Create a run and drive it with an optimiser."),
    "resume": ("modgait.cli.optimise_cmd", "resume", "Continue a run whose task manager stopped."),
    "coevolve": ("modgait.cli.coevolve_cmd", "coevolve", "Co-evolve robot bodies and their brains on the server."),
    "runs": ("modgait.cli.runs_cmd", "runs", "List runs, or show one run's history."),
    "simulate": ("modgait.cli.sim_cmd", "simulate", "Simulate trials of one parameter vector locally."),
    "validate": ("modgait.cli.validate_cmd", "validate", "Re-evaluate a run's best vectors on held-out trials."),
    "render": ("modgait.cli.render_cmd", "render", "Render a gait to an animated GIF."),
    "replay": ("modgait.cli.replay_cmd", "replay", "Watch a stored gait: GUI window, or MP4/GIF headless."),
    "robots": ("modgait.cli.sim_cmd", "robots", "List robot presets; export one as URDF."),
    "demo": ("modgait.cli.demo_cmd", "demo", "Zero-setup demo: server, workers and a run."),
    "experiment": ("modgait.cli.experiment_cmd", "experiment", "The models x methods comparison: run, export, report."),
    "workers": ("modgait.cli.workers_cmd", "workers", "List a server's workers and why jobs are waiting."),
    "plugins": ("modgait.cli.plugins_cmd", "plugins", "List the installed optimisers, controllers and objectives."),
}


# Optional dependencies -> the extra that installs them (pyproject.toml), so a command
# whose extra is missing says what to install instead of printing a traceback.
EXTRA_OF: dict[str, str] = {
    "flask": "server",
    "werkzeug": "server",
    "gunicorn": "server",
    "waitress": "server",
    "pymongo": "server",
    "bson": "server",
    "matplotlib": "experiment",
    "scipy": "experiment",
    "pandas": "data",
    "pyarrow": "data",
    "optuna": "optuna",
}


def missing_extra(exc: ModuleNotFoundError, command: str | None) -> click.ClickException | None:
    """The message for a missing optional dependency, or None when `exc` is something else."""
    top = (exc.name or "").split(".")[0]
    extra = EXTRA_OF.get(top)
    if extra is None:
        return None
    what = f"modgait {command}" if command else "this command"
    return click.ClickException(
        f"{what} needs {top}, which comes with the {extra!r} extra: pip install 'modgait[{extra}]'"
    )


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(name for name, (mod, _, _) in _COMMANDS.items() if _module_exists(mod))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in _COMMANDS:
            return None
        module_name, attr, _ = _COMMANDS[name]
        try:
            with interrupts_kept():  # a Ctrl-C while the command's libraries load still stops it
                module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            err = missing_extra(exc, name)
            if err is None:
                raise
            raise err from exc
        command: click.Command = getattr(module, attr)
        apply_envvars(command, [name])  # MODGAIT_<COMMAND>_<FLAG> for every option
        return command

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except ModuleNotFoundError as exc:  # a command imports its optional parts lazily
            err = missing_extra(exc, ctx.invoked_subcommand)
            if err is None:
                raise
            raise err from exc
        except KeyboardInterrupt:
            # Ctrl-C anywhere, the subcommand's lazy import included, exits with status 130
            # (128 + SIGINT, as a shell reports it) instead of click's "Aborted!" with status 1.
            click.echo("\ninterrupted", err=True)
            ctx.exit(130)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, _COMMANDS[name][2]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _module_exists(module_name: str) -> bool:
    return importlib.util.find_spec(module_name) is not None


@click.group(
    cls=LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "auto_envvar_prefix": ENV_PREFIX},
)
@click.version_option(package_name="modgait")
def main() -> None:
    """modgait: teach simulated modular robots to walk.

    Start one task server, launch workers on every machine you have, start
    optimisation runs and watch them over HTTP. Every option can also be set with a
    MODGAIT_* environment variable, shown in each command's --help: MODGAIT_SERVER,
    MODGAIT_TOKEN, MODGAIT_STORE, MODGAIT_DATA_DIR and MODGAIT_PUBLIC_URL wherever they
    apply, MODGAIT_<COMMAND>_<FLAG> for the rest (e.g. MODGAIT_WORKER_BATCH).
    """
