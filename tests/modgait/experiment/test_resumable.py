"""The grid through a real server and workers (4-D sphere cells, no pybullet): finished runs
are reused by name, an interrupted one is resumed without re-evaluating, closed ones skipped."""

from modgait.taskmanager.optimisers import make_optimiser

from modgait.experiment.audit import replay
from modgait.experiment.execute import GridExecutor, headline_finished, runs_by_name
from modgait.experiment.export import export
from modgait.experiment.grid import GridConfig, headline_cell


def _run_count(make_client):
    with make_client() as c:
        return sum(1 for _ in c.iter_runs())


def test_grid_runs_then_reuses_finished_runs(make_client, bench_cell):
    grid = [bench_cell("ga-floor"), bench_cell("cma-es"), bench_cell("random", seed=1)]
    seen = []
    first = GridExecutor(make_client, concurrency=2, on_outcome=seen.append).run(grid)
    assert [o.action for o in first] == ["created"] * 3
    assert all(o.status == "finished" and o.evaluations == 16 for o in first)
    assert len(seen) == 3 and _run_count(make_client) == 3
    again = GridExecutor(make_client, concurrency=3).run(grid)
    assert [o.action for o in again] == ["reused"] * 3
    assert [o.run_id for o in again] == [o.run_id for o in first]
    assert [o.best_fitness for o in again] == [o.best_fitness for o in first]
    assert _run_count(make_client) == 3  # nothing new was created


def test_interrupted_run_is_resumed_and_stored_evaluations_are_reused(make_client, bench_cell, tmp_path):
    cell = bench_cell("cma-es", budget=20)
    with make_client() as c:
        run = c.create_run(cell.spec())
        # what a task manager killed after posting its first generation leaves behind
        batch = make_optimiser("cma-es", 4, cell.seed, {}).ask()
        first_ids = c.post_evaluations(run["id"], 0, "g0", [v.tolist() for v in batch])
    [outcome] = GridExecutor(make_client).run([cell])
    assert outcome.action == "resumed" and outcome.run_id == run["id"] and outcome.status == "finished"
    with make_client() as c:
        evaluations = list(c.iter_evaluations(run["id"]))
    assert len(evaluations) == 20  # the budget, no evaluation twice
    assert [e["id"] for e in evaluations[: len(first_ids)]] == first_ids
    assert _run_count(make_client) == 1
    # the resumed run's exported history is what one uninterrupted optimiser asks
    with make_client() as c:
        export(c, [("grid", [cell])], tmp_path / "experiments", server_note="test server", held_out=False)
    [replayed] = replay(tmp_path / "experiments")
    assert replayed.ok and replayed.checked == 20, replayed


def test_cancelled_run_is_skipped_and_names_prefer_finished_runs(make_client, bench_cell):
    cell = bench_cell("random")
    with make_client() as c:
        run = c.create_run(cell.spec())
        c.patch_run(run["id"], status="cancelled")
    [outcome] = GridExecutor(make_client).run([cell])
    assert outcome.action == "skipped" and "cancelled" in outcome.message
    [done] = GridExecutor(make_client).run([bench_cell("ga-floor")])
    with make_client() as c:
        dup = c.create_run(bench_cell("ga-floor").spec())  # same name, not finished
        found = runs_by_name(c, [bench_cell("ga-floor"), cell])
    assert found[bench_cell("ga-floor").name]["id"] == done.run_id != dup["id"]
    assert found[cell.name]["status"] == "cancelled"


def test_a_run_of_the_same_name_with_other_settings_is_stale_and_not_reused(make_client, bench_cell):
    """After a default changes, the old run carrying a cell's name was made with other
    settings: a new run is made instead of reusing (or resuming) it."""
    cell = bench_cell("cma-es")
    with make_client() as c:
        spec = cell.spec()
        spec["algorithm"]["options"] = {"sigma0": 0.9}  # what an older default would have stored
        old = c.create_run(spec)
    [outcome] = GridExecutor(make_client).run([cell])
    assert outcome.action == "created" and outcome.run_id != old["id"] and outcome.status == "finished"
    with make_client() as c:
        assert runs_by_name(c, [cell])[cell.name]["id"] == outcome.run_id
        assert c.get_run(old["id"])["status"] == "created"  # left alone, not resumed


def test_a_runs_first_evaluations_do_not_depend_on_its_budget(make_client, bench_cell):
    """What grid.prefix_cell relies on: the 720-evaluation ga-report cell is the first 720
    evaluations of the headline run (same seed and options, budget on a generation boundary)."""
    short, long = bench_cell("ga-report", budget=24), bench_cell("ga-report", budget=40)  # 16 + 8, 16 + 3 x 8
    outcomes = GridExecutor(make_client, concurrency=2).run([short, long])
    with make_client() as c:
        a, b = (list(c.iter_evaluations(o.run_id, fields="summary")) for o in outcomes)
    assert len(a) == 24 and len(b) == 40
    assert [(e["params"], e["fitness"], [t["seed"] for t in e["trials"]]) for e in a] == \
        [(e["params"], e["fitness"], [t["seed"] for t in e["trials"]]) for e in b[:24]]


class _Runs:
    """Just enough of an ApiClient for runs_by_name: the server's runs."""

    def __init__(self, *runs):
        self.runs = runs

    def iter_runs(self, archived=False):
        # as the server lists them: archived runs only when asked
        return iter([run for run in self.runs if archived or not run.get("archived")])


def _stored(cell, status, **changes):
    spec = cell.spec()
    return {**spec, **changes, "id": f"run-{status}", "status": status, "created_at": "2026-12-16T00:00:00Z"}


def test_only_a_finished_headline_run_of_the_same_settings_counts_as_finished():
    config = GridConfig(duration_s=20.0, headline=False)
    head = headline_cell(config)
    assert headline_finished(_Runs(_stored(head, "finished")), config)
    assert not headline_finished(_Runs(_stored(head, "running")), config)
    assert not headline_finished(_Runs(), config)
    assert not headline_finished(_Runs(_stored(head, "finished", seed=7)), config)  # another run's settings


def test_an_archived_run_is_still_its_cells_run():
    """Archiving hides a run from the default list; the grid must not make it again."""
    config = GridConfig(duration_s=20.0, headline=False)
    head = headline_cell(config)
    assert headline_finished(_Runs(_stored(head, "finished", archived=True)), config)
