"""The example plugin package (examples/modgait-example-plugins) through modgait's
registries, as a lab's package would be used: discovered by entry points, validated by
the server, run by sim and the task manager's optimiser code, replayed for resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

QUAD_SINE = {
    "kind": "locomotion",
    "robot": {"preset": "quadruped"},
    "controller": {"type": "example-sine", "frequency_hz": 1.2},
    "objective": {"name": "example-distance-minus-energy", "options": {"energy_weight": 0.05}},
    "sim": {"duration_s": 1.5},
}


def test_discovered_through_entry_points(example_plugins) -> None:
    from click.testing import CliRunner
    from modgait.sim.plugins import controllers, objectives, optimisers

    from modgait.cli.plugins_cmd import plugins

    assert "example-hill-climber" in optimisers.names()
    assert "example-sine" in controllers.names()
    assert "example-distance-minus-energy" in objectives.names()
    out = CliRunner().invoke(plugins, ["--json"])
    rows = {(r["kind"], r["name"]): r for r in json.loads(out.output)}
    row = rows[("controller", "example-sine")]
    assert (row["package"], row["version"]) == ("modgait-example-plugins", "0.1.0")
    assert rows[("optimiser", "ga")]["package"] == "modgait"
    recipe = rows[("recipe", "example-careful-climb")]
    assert recipe["package"] == "modgait-example-plugins" and "first step of 0.1" in recipe["summary"]


def test_a_lab_recipe_resolves_like_a_builtin(example_plugins) -> None:
    from modgait.recipes import resolve

    problem = {"kind": "benchmark", "function": "sphere", "dimension": 3}
    method = resolve("example-careful-climb", problem, options={"batch_size": 4})
    assert (method.algorithm, method.options, method.budget) == (
        "example-hill-climber", {"step": 0.1, "batch_size": 4}, 400)
    assert method.problem == problem


def test_without_the_package_the_names_are_unknown() -> None:
    from modgait.sim.plugins import controllers
    from modgait.sim.problem import ProblemError, parse_problem

    assert "example-sine" not in controllers.names()
    with pytest.raises(ProblemError, match="unknown controller 'example-sine': installed controllers are cpg, fourier, lsm"):
        parse_problem(QUAD_SINE)


def test_optimiser_contract(example_plugins) -> None:
    from modgait.taskmanager.optimisers import OptionsError, make_optimiser, replay

    def sphere(x: np.ndarray) -> float:
        return -float(np.sum((5.12 * x) ** 2))

    opt = make_optimiser("example-hill-climber", 3, seed=4, options={"batch_size": 6})
    history = []
    first = None
    for _ in range(40):
        batch = opt.ask()
        assert all(np.array_equal(a, b) for a, b in zip(batch, opt.ask(), strict=True))
        values = [sphere(x) for x in batch]
        history.append((batch, values))
        opt.tell(batch, values)
        first = first if first is not None else opt.best[1]
    assert -opt.best[1] < 0.05 * -first  # it climbs
    # resume: a fresh instance replayed on the stored fitnesses asks the same next batch
    fresh = make_optimiser("example-hill-climber", 3, seed=4, options={"batch_size": 6})
    told = iter(history)
    assert replay(fresh, lambda batch: next(told, (None, None))[1]) == len(history)
    assert all(np.array_equal(a, b) for a, b in zip(fresh.ask(), opt.ask(), strict=True))
    with pytest.raises(OptionsError, match="example-hill-climber: option 'turbo': unknown option"):
        make_optimiser("example-hill-climber", 3, seed=0, options={"turbo": 1})


def test_controller_and_objective_contracts(example_plugins) -> None:
    from modgait.sim.controllers import make_controller
    from modgait.sim.problem import ProblemError, parse_problem

    from modgait import sim

    prob = parse_problem(QUAD_SINE)
    assert prob.dimension == 12 and prob.controller_name == "example-sine"
    normalised = prob.model_dump(mode="json")
    assert normalised["controller"] == {"type": "example-sine", "frequency_hz": 1.2}
    assert normalised["objective"]["options"] == {"energy_weight": 0.05, "flipped_penalty": 1.0}
    assert parse_problem(normalised).model_dump(mode="json") == normalised

    params = np.random.default_rng(0).uniform(-1, 1, 12)
    ctrl = make_controller(prob.controller, params, prob.layout, prob.controller_name)
    ctrl.initial_targets()
    planned = ctrl.plan_targets(np.full(5, 0.01))
    ctrl.initial_targets()
    stepped = np.array([ctrl.step(0.01) for _ in range(5)])
    np.testing.assert_allclose(planned, stepped)

    a = sim.evaluate(QUAD_SINE, params, 7)
    b = sim.evaluate(QUAD_SINE, params, 7)
    assert a.fitness == b.fitness  # deterministic in problem, params, seed
    m = a.metrics
    expected = m["distance"] - 0.05 * m["energy_j"] - (1.0 if m["flipped"] else 0.0)
    assert a.fitness == pytest.approx(expected, abs=1e-5)
    assert m["objective"] == "example-distance-minus-energy"
    with pytest.raises(ProblemError) as err:
        parse_problem({**QUAD_SINE, "controller": {"type": "example-sine", "frequency_hz": 50}})
    assert "controller.frequency_hz" in [d["loc"] for d in err.value.details]


def test_the_server_accepts_and_validates_them(example_plugins, tmp_path) -> None:
    from modgait.server import create_app

    client = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"}).test_client()
    ok = client.post("/api/v1/runs", json={"problem": QUAD_SINE, "algorithm": {"name": "example-hill-climber", "options": {"batch_size": 4}}})
    assert ok.status_code == 201, ok.get_json()
    run = ok.get_json()
    assert run["dimension"] == 12
    # the plugin names its parameters (docs/plugins.md): the run document carries them
    assert [p["name"] for p in run["parameters"][:3]] == [
        "amplitude.core/left/right#0", "offset.core/left/right#0", "phase.core/left/right#0"]
    assert run["algorithm"]["options"] == {"batch_size": 4, "step": 0.3, "shrink": 0.85, "min_step": 1e-6}
    bad = client.post("/api/v1/runs", json={"problem": QUAD_SINE, "algorithm": {"name": "example-hill-climber", "options": {"step": -1}}})
    assert bad.status_code == 400 and bad.get_json()["error"]["code"] == "invalid_options"


def test_resume_on_a_host_without_the_optimiser_refuses_clearly(example_plugins, tmp_path) -> None:
    import sys

    from click.testing import CliRunner
    from modgait.protocol.client import ApiClient
    from modgait.server.embedded import live_server
    from modgait.sim.plugins import REGISTRIES

    from modgait.cli.optimise_cmd import resume, version_drift

    with live_server(f"sqlite:///{tmp_path}/m.db") as url:
        with ApiClient(url) as client:
            run = client.create_run({"problem": QUAD_SINE, "algorithm": {"name": "example-hill-climber"},
                                     "budget": {"max_evaluations": 8}, "seed": 3})  # fmt: skip
        assert version_drift(run) == []  # same host, same packages
        # this host loses the package (a task manager's machine where it was never installed)
        for entry in example_plugins:
            sys.path.remove(entry)
        for registry in REGISTRIES.values():
            registry.refresh()
        drift = version_drift(run)
        assert any("optimiser 'example-hill-climber' (package modgait-example-plugins 0.1.0) is not installed here" in d for d in drift)
        out = CliRunner().invoke(resume, [run["id"], "--server", url, "--no-render", "-q"])
        assert out.exit_code == 1, out.output
        assert "unknown algorithm 'example-hill-climber'" in out.output
        assert "Traceback" not in out.output


def test_a_package_installed_beside_a_running_server_is_found_and_an_upgrade_is_named(
    install_later, tmp_path, monkeypatch
) -> None:
    from modgait.server import create_app
    from modgait.sim import plugins

    monkeypatch.setattr(plugins, "RESCAN_INTERVAL_S", 0.0)  # no waiting between rescans here
    client = create_app({"STORE_URL": f"sqlite:///{tmp_path}/m.db"}).test_client()
    body = {"problem": {"kind": "benchmark", "function": "sphere", "dimension": 2},
            "algorithm": {"name": "example-hill-climber", "options": {"batch_size": 4}}}
    before = client.post("/api/v1/runs", json=body)
    assert before.status_code == 400 and before.get_json()["error"]["code"] == "unknown_plugin"
    info = install_later()  # pip install beside the running server: found, no restart
    assert client.post("/api/v1/runs", json=body).status_code == 201
    # pip install --upgrade: the server keeps the code it loaded, and its refusals say so
    metadata = info / "METADATA"
    metadata.write_text(metadata.read_text().replace("Version: 0.1.0", "Version: 0.2.0"))
    assert plugins.stale_plugins() == [
        "optimiser 'example-hill-climber' was loaded from modgait-example-plugins 0.1.0, but "
        "modgait-example-plugins 0.2.0 is installed now: restart this process to load it"]
    refused = client.post("/api/v1/runs", json={**body, "algorithm": {"name": "example-hill-climber", "options": {"new_option": 1}}})
    message = refused.get_json()["error"]["message"]
    assert refused.status_code == 400 and "option 'new_option': unknown option" in message
    assert "0.2.0 is installed now: restart the server to load it" in message


def test_the_cli_gets_flags_from_the_plugin_controllers_spec(example_plugins) -> None:
    """The sine controller's spec field ``frequency_hz`` becomes ``--example-sine-frequency-hz``
    with the spec's description and default, in a process started with the package installed."""
    def modgait(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "modgait", *args], capture_output=True, text=True,
                              timeout=120, env={**os.environ, "COLUMNS": "400"})

    helps = " ".join(modgait("simulate", "--help").stdout.split())
    assert "--example-sine-frequency-hz FLOAT RANGE example-sine: Frequency of every joint's sine [1.5]" in helps
    out = modgait("simulate", "--controller", "example-sine", "--example-sine-frequency-hz", "1.2",
                  "--duration", "0.5", "--trials", "1", "--params", "zeros", "--objective", "distance")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["problem"]["controller"] == {"type": "example-sine", "frequency_hz": 1.2}
    wrong = modgait("simulate", "--controller", "example-sine", "--example-sine-frequency-hz", "50")
    assert wrong.returncode == 2 and "Invalid value for '--example-sine-frequency-hz'" in wrong.stderr
