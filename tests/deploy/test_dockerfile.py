"""Dockerfile and .dockerignore: the image is built from files that exist and are sent."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest


def copy_sources(kit: Any) -> list[str]:
    """Sources of COPY/ADD from the build context (not `--from=` another stage)."""
    sources = []
    for instruction, args in kit.dockerfile_instructions():
        if instruction not in ("COPY", "ADD"):
            continue
        words = args.split()
        if any(w.startswith("--from=") for w in words):
            continue
        words = [w for w in words if not w.startswith("--")]
        sources.extend(words[:-1])
    return sources


def ignore_patterns(root: Path) -> list[str]:
    lines = (root / ".dockerignore").read_text().splitlines()
    return [line.strip() for line in lines if line.strip() and not line.startswith("#")]


def ignored(relpath: str, patterns: list[str]) -> bool:
    """Docker's rule, enough for our patterns: a pattern matches the path or one of its
    parent directories; `*` stays within one path segment, `**` spans any number of them;
    a later `!pattern` re-includes; the last matching pattern wins."""
    parts = relpath.split("/")
    prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
    result = False
    for pattern in patterns:
        negate = pattern.startswith("!")
        regex = _to_regex(pattern.lstrip("!").strip("/"))
        if any(regex.fullmatch(prefix) for prefix in prefixes):
            result = not negate
    return result


def _to_regex(pattern: str) -> re.Pattern[str]:
    out = ""
    i = 0
    while i < len(pattern):
        if pattern.startswith("**/", i):
            out, i = out + "(?:.*/)?", i + 3
        elif pattern.startswith("**", i):
            out, i = out + ".*", i + 2
        elif pattern[i] == "*":
            out, i = out + "[^/]*", i + 1
        elif pattern[i] == "?":
            out, i = out + "[^/]", i + 1
        else:
            out, i = out + re.escape(pattern[i]), i + 1
    return re.compile(out)


def test_base_image_and_stages(kit: Any) -> None:
    froms = [args for instruction, args in kit.dockerfile_instructions() if instruction == "FROM"]
    assert froms, "no FROM"
    for args in froms:
        assert args.split()[0] == "python:3.11-slim", args


def test_copied_files_exist_and_are_in_the_context(kit: Any, root: Path) -> None:
    patterns = ignore_patterns(root)
    sources = copy_sources(kit)
    assert sources
    for source in sources:
        path = root / source
        assert path.exists(), f"Dockerfile copies {source}, which does not exist"
        assert not ignored(source, patterns), f".dockerignore excludes {source}, which the Dockerfile copies"
        files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else [path]
        for file in files:
            rel = file.relative_to(root).as_posix()
            if "__pycache__" in rel or rel.endswith(".pyc"):
                continue
            assert not ignored(rel, patterns), f".dockerignore drops {rel} from the image"


def test_every_package_and_the_readme_are_copied(kit: Any, root: Path) -> None:
    pyproject = tomllib.loads((root / "pyproject.toml").read_text())
    sources = {s.rstrip("/") for s in copy_sources(kit)}
    assert "pyproject.toml" in sources
    assert pyproject["project"]["readme"] in sources, "pip needs the readme to build the wheel"
    assert "setup.py" in sources, "setup.py maps the folders under modgait"
    # every top-level package directory that exists (setup.py installs each under modgait)
    for init in root.glob("*/__init__.py"):
        assert init.parent.name in sources, f"{init.parent.name}/ is a package the image lacks"


def test_runs_modgait_as_non_root(kit: Any, root: Path) -> None:
    instructions = kit.dockerfile_instructions()
    final = instructions[max(i for i, (ins, _) in enumerate(instructions) if ins == "FROM"):]
    users = [args for ins, args in final if ins == "USER"]
    assert users and users[-1].split(":")[0] not in ("root", "0"), "the final stage must drop root"
    entrypoints = [args for ins, args in final if ins == "ENTRYPOINT"]
    assert entrypoints and json.loads(entrypoints[-1]) == ["modgait"]
    scripts = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]
    assert "modgait" in scripts
    exposed = [args for ins, args in final if ins == "EXPOSE"]
    assert exposed == [kit.dockerfile_env()["MODGAIT_PORT"]]


def test_dockerignore_matcher(root: Path) -> None:
    # The matcher must be able to say yes, or the test above proves nothing.
    patterns = ["tests", "**/__pycache__", "*.db", "!keep.db"]
    assert ignored("tests/deploy/test_x.py", patterns)
    assert ignored("server/__pycache__/a.pyc", patterns)
    assert ignored("x.db", patterns) and not ignored("keep.db", patterns)
    assert not ignored("server/app.py", patterns) and not ignored("sub/x.db", patterns)
    assert ignored("modgait-data/modgait.db", ignore_patterns(root))


@pytest.mark.parametrize("secret", [".env", "modgait-data"])
def test_local_state_never_enters_the_image(root: Path, secret: str) -> None:
    assert ignored(secret, ignore_patterns(root))


def test_no_compiler_in_the_runtime_stage(kit: Any) -> None:
    instructions = kit.dockerfile_instructions()
    last_from = max(i for i, (ins, _) in enumerate(instructions) if ins == "FROM")
    runtime = " ".join(args for ins, args in instructions[last_from:] if ins == "RUN")
    assert not re.search(r"build-essential|\bgcc\b|g\+\+", runtime)
    assert "--no-index" in runtime, "the runtime stage installs the build stage's wheels only"


def test_image_installs_the_extras_its_services_need(kit: Any, root: Path, modgait_services: dict[str, Any]) -> None:
    # the core is a worker's; the compose file runs `modgait server` from this image too,
    # which needs the server extra (flask, gunicorn, pymongo)
    pyproject = tomllib.loads((root / "pyproject.toml").read_text())
    assert not any(r.startswith(("flask", "gunicorn", "pymongo")) for r in pyproject["project"]["dependencies"])
    assert "server" in pyproject["project"]["optional-dependencies"]
    assert any(svc["command"][0] == "server" for svc in modgait_services.values())
    runs = [args for ins, args in kit.dockerfile_instructions() if ins == "RUN"]
    wheel = [r for r in runs if "pip wheel" in r]
    install = [r for r in runs if "pip install" in r and "--no-index" in r]
    assert wheel and re.search(r"'?\.\[[^\]]*\bserver\b[^\]]*\]'?", wheel[0]), wheel
    assert install and re.search(r"modgait\[[^\]]*\bserver\b[^\]]*\]", install[0]), install
