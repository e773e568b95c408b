"""deploy/slurm/modgait-workers.sbatch: a valid bash script with the #SBATCH lines an
array of workers needs, that runs `modgait worker` with the server and token taken from
the environment (checked by running it with a stand-in `modgait` on PATH)."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

SCRIPT = Path("deploy") / "slurm" / "modgait-workers.sbatch"
REQUIRED = ("job-name", "array", "cpus-per-task", "time", "output", "signal")


def sbatch_options(text: str) -> dict[str, str]:
    """`#SBATCH --key=value` lines before the first command, as {key: value}. Slurm stops
    reading #SBATCH lines at the first line that is neither a comment nor blank."""
    options: dict[str, str] = {}
    for line in text.splitlines()[1:]:
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            break
        match = re.match(r"#SBATCH\s+--([a-z-]+)(?:[= ](\S+))?", stripped)
        if match:
            options[match[1]] = match[2] or ""
    return options


@pytest.fixture(scope="module")
def text(root: Path) -> str:
    return (root / SCRIPT).read_text()


def test_is_valid_bash(root: Path, text: str) -> None:
    assert text.startswith("#!/bin/bash\n")
    bash = shutil.which("bash")
    assert bash, "bash is needed to check the script"
    result = subprocess.run([bash, "-n", str(root / SCRIPT)], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr


def test_has_the_sbatch_lines_an_array_of_workers_needs(text: str) -> None:
    options = sbatch_options(text)
    missing = [key for key in REQUIRED if key not in options]
    assert not missing, f"#SBATCH lines missing (or after the first command): {missing}"
    assert re.fullmatch(r"\d+-\d+(%\d+)?", options["array"]), options["array"]
    assert int(options["cpus-per-task"]) >= 1
    assert "%a" in options["output"], "one log per array task"
    # the worker gets SIGTERM before the time limit, and the batch shell passes it on
    assert re.fullmatch(r"B:TERM@\d+", options["signal"]), options["signal"]


def test_parser_sees_lines_only_before_the_first_command() -> None:
    # the check above must be able to fail
    assert sbatch_options("#!/bin/bash\n#SBATCH --array=0-1\necho\n#SBATCH --time=1\n") == {"array": "0-1"}


def test_runs_modgait_worker_with_the_environment(kit: Any, text: str) -> None:
    commands = [line.strip() for line in text.splitlines() if re.match(r"\s*exec\s+modgait\b", line)]
    assert len(commands) == 1, "the script must exec exactly one `modgait worker`"
    argv = shlex.split(commands[0])[1:]
    assert argv[:2] == ["modgait", "worker"]
    assert "--token" not in argv and "MODGAIT_TOKEN" not in commands[0], "keep the token out of `ps`"
    for name in ("MODGAIT_SERVER", "MODGAIT_TOKEN"):
        assert f'"${{{name}:?' in text, f"{name} must be required, with a message"
    # the flags are real ones of the real click command
    env = {"MODGAIT_SERVER": "http://s:8642", "MODGAIT_TOKEN": "t", "MODGAIT_WORKER_PROCS": "8"}
    parsed = kit.parse(["worker", "--idle-exit", "600"], env)
    assert parsed.value("--server") == "http://s:8642"
    assert parsed.value("--token") == "t"
    assert parsed.value("--procs") == 8
    assert {"MODGAIT_SERVER", "MODGAIT_TOKEN", "MODGAIT_WORKER_PROCS"} <= parsed.envvars()


def _run(root: Path, tmp_path: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """Run the script as Slurm would, with a stand-in `modgait` that prints what it got."""
    fake = tmp_path / "bin" / "modgait"
    fake.parent.mkdir(exist_ok=True)
    fake.write_text(
        "#!/bin/bash\n"
        'echo "argv: $*"\n'
        'echo "server: $MODGAIT_SERVER"\n'
        'echo "token: $MODGAIT_TOKEN"\n'
        'echo "procs: $MODGAIT_WORKER_PROCS"\n'
    )
    fake.chmod(0o755)
    base = {"PATH": f"{fake.parent}:{os.environ.get('PATH', '/usr/bin:/bin')}", "HOME": str(tmp_path)}
    return subprocess.run(
        ["bash", str(root / SCRIPT)], env={**base, **env}, capture_output=True, text=True,
        timeout=30, cwd=tmp_path,
    )


def test_script_execs_the_worker(root: Path, tmp_path: Path) -> None:
    env = {"MODGAIT_SERVER": "http://198.18.0.1:8642", "MODGAIT_TOKEN": "secret-x",
           "SLURM_CPUS_PER_TASK": "6", "SLURM_ARRAY_TASK_ID": "3"}
    result = _run(root, tmp_path, env)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "argv: worker --idle-exit 600" in out
    assert "server: http://198.18.0.1:8642" in out and "token: secret-x" in out
    assert "procs: 6" in out, "one simulator process per allocated CPU"
    assert "secret-x" not in out.split("argv:")[1].splitlines()[0]
    # IDLE_EXIT_S=0 keeps the workers: no --idle-exit at all
    result = _run(root, tmp_path, {**env, "IDLE_EXIT_S": "0"})
    assert "argv: worker\n" in result.stdout


def test_script_refuses_to_start_without_server_or_token(root: Path, tmp_path: Path) -> None:
    result = _run(root, tmp_path, {"MODGAIT_TOKEN": "t"})
    assert result.returncode != 0 and "MODGAIT_SERVER" in result.stderr
    assert "argv:" not in result.stdout
    result = _run(root, tmp_path, {"MODGAIT_SERVER": "http://s:8642"})
    assert result.returncode != 0 and "MODGAIT_TOKEN" in result.stderr


def test_env_file_is_read(root: Path, tmp_path: Path) -> None:
    env_file = tmp_path / "worker.env"
    env_file.write_text("MODGAIT_SERVER=http://from-file:8642\nMODGAIT_TOKEN=file-token\n")
    result = _run(root, tmp_path, {"MODGAIT_ENV_FILE": str(env_file)})
    assert result.returncode == 0, result.stderr
    assert "server: http://from-file:8642" in result.stdout and "token: file-token" in result.stdout


def test_task_manager_script_runs_modgait_with_its_arguments_and_is_never_requeued(root: Path, tmp_path: Path) -> None:
    script = root / "deploy" / "slurm" / "modgait-taskmanager.sbatch"
    text = script.read_text()
    assert subprocess.run(["bash", "-n", str(script)], capture_output=True, timeout=30).returncode == 0
    # a requeued `optimise` would create a second run: a stopped run is resumed instead
    assert "no-requeue" in sbatch_options(text) and "requeue" not in sbatch_options(text)
    fake = tmp_path / "bin" / "modgait"
    fake.parent.mkdir()
    fake.write_text('#!/bin/bash\necho "argv: $*"\n')
    fake.chmod(0o755)
    env = {"PATH": f"{fake.parent}:/usr/bin:/bin", "HOME": str(tmp_path),
           "MODGAIT_SERVER": "http://198.18.0.1:8642", "MODGAIT_TOKEN": "secret-y"}  # fmt: skip
    result = subprocess.run(["bash", str(script), "resume", "abc123"], env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 0 and "argv: resume abc123" in result.stdout, result.stderr
    result = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode == 64 and "usage" in result.stderr
    del env["MODGAIT_TOKEN"]
    result = subprocess.run(["bash", str(script), "resume", "abc123"], env=env, capture_output=True, text=True, timeout=30)
    assert result.returncode != 0 and "MODGAIT_TOKEN" in result.stderr and "argv:" not in result.stdout
