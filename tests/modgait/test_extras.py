"""Optional extras: a worker host installs the core only (no flask, gunicorn, pymongo,
matplotlib, scipy), and the worker really runs without them; a command whose extra is
missing says which one to install."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

from modgait.protocol.client import ApiClient
from modgait.server.embedded import live_server

ROOT = Path(__file__).resolve().parents[2]
NOT_ON_A_WORKER = ("flask", "werkzeug", "gunicorn", "waitress", "pymongo", "bson", "matplotlib", "scipy",
                   "pandas", "pyarrow")

# a Python that cannot import NOT_ON_A_WORKER, as on a host with the core alone
BLOCKER = f"""
import sys
BLOCK = {NOT_ON_A_WORKER!r}
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCK:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, Blocker())
from modgait.cli import main
main()
"""


def _modgait(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", BLOCKER, *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _name(requirement: str) -> str:
    for sep in "<>=![; ":
        requirement = requirement.split(sep)[0]
    return requirement.lower()


def test_core_dependencies_are_a_workers() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = {_name(r) for r in project["dependencies"]}
    assert not core & {"flask", "gunicorn", "pymongo", "matplotlib", "scipy", "pandas", "pyarrow"}
    extras = project["optional-dependencies"]
    assert {_name(r) for r in extras["server"]} >= {"flask", "gunicorn", "pymongo"}
    assert "scipy" in {_name(r) for r in extras["experiment"]}, "modgait.experiment.stats uses scipy.stats"
    assert "worker" in extras
    # CI's `pip install -e '.[test]'` still installs everything
    assert any(r.replace(" ", "").startswith("modgait[") and {"server", "experiment", "data"} <=
               set(r.split("[")[1].rstrip("]").split(",")) for r in extras["test"])


def test_blocker_blocks() -> None:
    # the checks below mean something only if the blocker really hides the modules
    code = BLOCKER.replace("from modgait.cli import main\nmain()", "import flask")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode != 0 and "No module named 'flask'" in result.stderr


def test_worker_side_commands_run_without_the_extras() -> None:
    for args in (["worker", "--help"], ["optimise", "--help"], ["runs", "--help"],
                 ["replay", "--help"], ["robots"], ["--help"]):
        result = _modgait(*args)
        assert result.returncode == 0, (args, result.stderr[-2000:])


def test_a_worker_without_the_extras_does_real_work(tmp_path: Path) -> None:
    with live_server(f"sqlite:///{tmp_path}/modgait.db") as url:
        client = ApiClient(url)
        run = client.create_run({"problem": {"kind": "benchmark", "function": "sphere", "dimension": 3},
                                 "algorithm": {"name": "random"}, "budget": {"max_evaluations": 4},
                                 "trials": 2, "seed": 1})
        ids = client.post_evaluations(run["id"], 0, "g0", [[0.1 * i, 0.2, -0.3] for i in range(4)])
        result = _modgait("worker", "--server", url, "--procs", "1", "--wait", "1", "--idle-exit", "3",
                          timeout=180)
        assert result.returncode == 0, result.stderr[-3000:]
        done = client.wait_evaluations(ids, timeout_s=0)["done"]
        client.close()
    assert sorted(e["id"] for e in done) == sorted(ids)
    assert all(e["status"] == "done" and e["fitness"] is not None for e in done)


def test_a_command_without_its_extra_names_it() -> None:
    result = _modgait("server", "--help")
    assert result.returncode == 1
    assert "pip install 'modgait[server]'" in result.stderr and "Traceback" not in result.stderr
