"""Every command a reader copies from a ```bash block of README.md, docs/ and experiments/ parses:
`modgait ...` with the real click group, `python -m experiments.fast_gaits ...` with the study's
own parser (nothing runs). A renamed flag or subcommand fails here instead of in a user's shell."""

from __future__ import annotations

import os
import re
import shlex
from collections.abc import Iterator
from pathlib import Path

import click
import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "experiments").glob("*.md"))]
COMMAND = re.compile(r"^(?:[A-Z_]+=\S+ )*(modgait|python -m experiments\.fast_gaits) ")


def quoted_commands(text: str) -> Iterator[tuple[int, str, list[str]]]:
    """(line, program, arguments) of each command line of the page's shell blocks, continued
    lines joined, leading VAR=value assignments, comments, `&` and redirections left out."""
    shell, pending, start = False, "", 0
    for number, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            shell = line.strip() in ("```bash", "```sh") and not shell
            continue
        if not shell or not (pending or COMMAND.match(line.strip())):
            continue
        start = start if pending else number
        pending += line.strip().removesuffix("\\") + " "
        if line.rstrip().endswith("\\"):
            continue
        words = shlex.split(pending, comments=True)
        pending = ""
        while words and "=" in words[0] and not words[0].startswith("-"):
            words.pop(0)
        cut = next((i for i, w in enumerate(words) if w in ("&", ">", "|", "&&") or w.startswith(">")), len(words))
        words = words[:cut]
        program = "modgait" if words[0] == "modgait" else "experiments.fast_gaits"
        yield start, program, words[1 if program == "modgait" else 3:]


def parse_modgait(args: list[str]) -> None:
    """Parse `modgait ARGS` down to its last subcommand, as the CLI does, running nothing."""
    from modgait.cli import main

    command: click.Command = main
    ctx = main.make_context("modgait", list(args))
    while isinstance(command, click.Group):
        rest = [*getattr(ctx, "_protected_args", []), *ctx.args]
        if not rest and command.invoke_without_command:
            return  # `modgait runs`: the group runs itself
        name, sub, rest = command.resolve_command(ctx, rest)
        assert sub is not None and name is not None
        command, ctx = sub, sub.make_context(name, rest, parent=ctx)


def _controllers() -> list[str]:
    from modgait.sim.plugins import controllers

    return controllers.names()


def commands() -> list[tuple[str, str, list[str]]]:
    return [(f"{page.relative_to(ROOT)}:{line}", program, args) for page in PAGES
            for line, program, args in quoted_commands(page.read_text())]


@pytest.mark.parametrize(("where", "program", "args"), commands(), ids=lambda v: v if isinstance(v, str) else "")
def test_a_quoted_command_parses(where: str, program: str, args: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)  # paths in commands are the repository's
    for name in [k for k in os.environ if k.startswith("MODGAIT_")]:
        monkeypatch.delenv(name)
    if any(word.startswith("example-") for word in args) and "example-sine" not in _controllers():
        pytest.skip("names the example plugins, which the page installs first (tests/examples checks them)")
    if program == "modgait":
        try:
            parse_modgait(args)
        except click.ClickException as exc:
            pytest.fail(f"{where}: modgait {shlex.join(args)}: {exc.format_message()}")
    else:
        from experiments.fast_gaits.cli import parser

        try:
            parser().parse_args(args)
        except SystemExit:
            pytest.fail(f"{where}: python -m experiments.fast_gaits {shlex.join(args)} does not parse")


def test_the_reader_finds_the_commands_and_sees_a_wrong_flag() -> None:
    text = "```bash\nmodgait simulate --robot snake \\\n    --cpg-offset-span 1   # a note\nls\n```\n" \
           "```\nmodgait server on http://x/\n```\n"
    assert list(quoted_commands(text)) == [(2, "modgait", ["simulate", "--robot", "snake", "--cpg-offset-span", "1"])]
    assert len(commands()) > 80
    with pytest.raises(click.UsageError):
        parse_modgait(["simulate", "--cpg-offset-spam", "1"])
