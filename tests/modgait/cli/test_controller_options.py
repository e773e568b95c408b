"""modgait.cli.controller_options: a flag for every field of every controller's spec, its help
showing the spec's default, a plugin's controller included; wrong values are usage errors, and
the hand-written flags of earlier releases still work and name their replacements."""

from __future__ import annotations

from typing import Literal

import click
import pytest
from click.testing import CliRunner
from modgait.sim.controllers.spec import CPGSpec, FourierSpec, LSMSpec
from modgait.sim.problem import NEW_PROBLEM_CONTROLLER
from pydantic import BaseModel, ConfigDict, Field

from modgait.cli import main
from modgait.cli.controller_options import ControllerOptions
from modgait.cli.problem_options import CONTROLLER_OPTIONS, problem_from_options, problem_options


def _help_of(command: click.Command) -> dict[str, str]:
    """Each option's first spelling -> its help as --help renders it (one line)."""
    ctx = click.Context(command, terminal_width=400)
    out = {}
    for param in command.get_params(ctx):
        record = param.get_help_record(ctx)
        if record is not None:
            out[param.opts[0]] = " ".join(record[1].split())
    return out


@click.command()
@problem_options
def show(**kw: object) -> None:
    click.echo(problem_from_options(**kw)["controller"])


@pytest.mark.parametrize(("controller", "spec"), [("cpg", CPGSpec), ("fourier", FourierSpec), ("lsm", LSMSpec)])
def test_every_builtin_spec_field_has_a_flag_showing_its_default(controller: str, spec: type[BaseModel]) -> None:
    helps = _help_of(show)
    fields = [name for name in spec.model_fields if name != "type"]
    assert fields
    for name in fields:
        flag = f"--{controller}-{name.replace('_', '-')}"
        assert flag in helps, flag
        default = spec.model_fields[name].default
        shown = str(default).lower() if isinstance(default, bool) else f"{default:g}"
        if name in NEW_PROBLEM_CONTROLLER.get(controller, {}):
            shown = f"{NEW_PROBLEM_CONTROLLER[controller][name]:g}; absent from a stored problem: {shown}"
        assert f"[{shown}]" in helps[flag], (flag, helps[flag])
        assert helps[flag].startswith(f"{controller}: ")


def test_the_hand_written_flags_are_gone_from_the_help_but_still_work() -> None:
    helps = _help_of(show)
    assert "--freq-range" not in helps and "--frequency" not in helps and "--offset-span" not in helps
    out = CliRunner().invoke(show, ["--freq-range", "0.2,2", "--offset-span", "1.5"])
    assert out.exit_code == 0, out.output
    assert "'freq_min_hz': 0.2, 'freq_max_hz': 2.0" in out.stdout and "'offset_span': 1.5" in out.stdout
    assert "--freq-range is deprecated; use --cpg-freq-min-hz 0.2 --cpg-freq-max-hz 2" in out.stderr
    assert "--offset-span is deprecated; use --cpg-offset-span 1.5" in out.stderr
    lsm = CliRunner().invoke(show, ["--controller", "lsm", "--frequency", "1.25", "--neurons", "7"])
    assert "'neurons': 7" in lsm.stdout and "'frequency_hz': 1.25" in lsm.stdout
    assert "--frequency is deprecated; use --lsm-frequency-hz 1.25" in lsm.stderr


def test_generated_flags_reach_the_problem() -> None:
    out = CliRunner().invoke(show, ["--cpg-shared-offset", "--cpg-coupling-weight", "5", "--cpg-phase-span", "2"])
    assert out.exit_code == 0, out.output
    assert "'coupling_weight': 5.0" in out.stdout and "'phase_span': 2.0" in out.stdout
    assert "'shared_offset': True" in out.stdout and "'offset_span': 2.0" in out.stdout  # a new problem's
    off = CliRunner().invoke(show, ["--cpg-no-shared-offset"])
    assert "'shared_offset': False" in off.stdout
    fourier = CliRunner().invoke(show, ["--controller", "fourier", "--fourier-harmonics", "3"])
    assert "'harmonics': 3" in fourier.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--cpg-offset-span", "3"], "Invalid value for '--cpg-offset-span'"),
        (["--controller", "lsm", "--lsm-neurons", "many"], "'many' is not a valid integer range"),
        (["--fourier-harmonics", "3"], "--fourier-harmonics is an option of the fourier controller, not of cpg"),
        (["--controller", "lsm", "--frequency", "fast"], "Invalid value for --frequency"),
        (["--controller", "lsm", "--offset-span", "2"], "--offset-span does not apply to the lsm controller"),
        (["--cpg-freq-min-hz", "3", "--cpg-freq-max-hz", "2"], "freq_min_hz must be smaller"),
        (["--controller", "fourier", "--controller-option", "harmonics=0"], "controller.harmonics"),
    ],
)
def test_a_wrong_value_is_a_usage_error(args: list[str], message: str) -> None:
    out = CliRunner().invoke(main, ["simulate", *args, "--params", "zeros"])
    assert out.exit_code == 2, out.output
    assert message in " ".join(out.output.split())
    assert "Traceback" not in out.output


def test_a_generated_flag_beside_a_whole_problem_is_refused() -> None:
    whole = '{"kind": "benchmark", "function": "sphere", "dimension": 2}'
    out = CliRunner().invoke(main, ["simulate", "--problem", whole, "--cpg-phase-span", "2", "--params", "zeros"])
    assert out.exit_code == 2 and "--cpg-phase-span would be ignored" in out.output


class _ToySpec(BaseModel):
    """A plugin's spec with a field of every kind a flag is made for."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    gain: float = Field(0.5, gt=0.0, le=4.0, description="how hard it pushes")
    taps: int = Field(3, ge=1, le=9)
    mode: Literal["sine", "square"] = "sine"
    mirrored: bool = True
    weights: list[float] = Field(default_factory=lambda: [1.0, 2.0], description="one weight per tap")


def test_a_plugin_controller_gets_flags_from_its_spec() -> None:
    options = ControllerOptions({"toy": _ToySpec}, taken={"--toy-gain"})  # a spelling already taken is left out

    @click.command()
    def toy(**kw: object) -> None:
        click.echo(options.values("toy", kw))

    for option in reversed(options.options):
        toy = option(toy)
    helps = _help_of(toy)
    assert "--toy-gain" not in helps
    assert helps["--toy-taps"].startswith("toy: taps [3].") and "1<=x<=9" in helps["--toy-taps"]
    assert helps["--toy-mode"] == "toy: mode [sine]."
    assert helps["--toy-mirrored"] == "toy: mirrored [true]."
    assert helps["--toy-weights"] == "toy: one weight per tap [[1.0, 2.0]]."
    out = CliRunner().invoke(toy, ["--toy-taps", "4", "--toy-mode", "square", "--toy-no-mirrored",
                                   "--toy-weights", "[0.5, 1]"])
    assert out.exit_code == 0, out.output
    assert out.stdout.strip() == "{'taps': 4, 'mode': 'square', 'mirrored': False, 'weights': [0.5, 1]}"
    wrong = CliRunner().invoke(toy, ["--toy-mode", "triangle"])
    assert wrong.exit_code == 2 and "Invalid value for '--toy-mode'" in wrong.output


def test_the_installed_controllers_have_their_flags() -> None:
    assert set(CONTROLLER_OPTIONS.specs) >= {"cpg", "fourier", "lsm"}
    assert {flag.flag for flag, _ in CONTROLLER_OPTIONS.flags} >= {"--cpg-offset-span", "--lsm-reservoir-seed"}
