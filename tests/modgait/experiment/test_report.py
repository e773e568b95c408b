from modgait.experiment.aggregate import RunHistory, cell_stats
from modgait.experiment.grid import GridConfig
from modgait.experiment.machine import quote_table
from modgait.experiment.report import ReportInput, command_for, render_markdown, speed_bl_s

MACHINE = {"cpus": "2", "cpu_model": "Test CPU", "system": "Linux", "python": "3.11", "date": "2026-01-01 00:00 UTC"}


def _runs():
    out = []
    table = {  # (controller, method): per-seed fitness histories
        ("cpg", "ga"): [[1.0, 2.0, 6.0], [1.0, 5.0, 4.0]],
        ("cpg", "nelder-mead"): [[3.0, 3.0, 3.0], [2.0, 2.0, 2.0]],
        ("fourier", "ga"): [[1.0, 1.0, 2.0], [1.0, 1.5, 1.5]],
        ("fourier", "nelder-mead"): [[1.0, 1.0, 1.0], [0.5, 1.0, 1.0]],
        ("cpg", "ga-report"): [[1.0, 2.0, 2.0], [1.0, 1.0, 2.0]],
        ("cpg", "cma-es-tuned"): [[1.0, 4.0, 8.0], [2.0, 6.0, 6.0]],
    }
    for (controller, method), seeds in table.items():
        for seed, fitness in enumerate(seeds):
            out.append(RunHistory(f"{controller}-{method}-{seed}", controller, method, seed, fitness))
    return out


def _input(**kw):
    config = GridConfig(controllers=("fourier", "cpg"), methods=("ga", "nelder-mead"), seeds=(0, 1), budget=3,
                        push_methods=("ga-report", "cma-es-tuned"))
    return ReportInput(config, cell_stats(_runs()), 0.5, MACHINE, **kw)


def test_table_has_mean_spread_speed_and_evaluations_per_cell():
    md = render_markdown(_input(wall_s=600.0, evaluations=36, plots={"cpg": "x/curves-cpg.png"}))
    # cpg/ga: finals 6 and 5 -> 5.50 ± 0.71; best 6 m in 10 s of a 0.5 m body = 1.2 BL/s;
    # half own best: 3 (6.0 at the 3rd) and 2 (5.0 at the 2nd); grid best 8 -> half 4: 3, 2
    assert "| cpg | ga | 2 | 5.50 ± 0.71 | 5.00 … 6.00 | — | 1.200 | 2 (3, 2) | 3, 2 |" in md
    assert "| fourier | nelder-mead | 2 | 1.00 ± 0.00 | 1.00 … 1.00 | — | 0.200 | 1 (1, 1) | —, — |" in md
    assert "![cpg: best so far vs evaluations](x/curves-cpg.png)" in md
    assert "10.0 min for 36 evaluations (108 trials)" in md
    assert "budget **3 evaluations**" in md and "Test CPU" in md


def test_comparison_says_where_it_agrees_and_where_not():
    md = render_markdown(_input())
    assert "GA's mean final best is higher on 2 of 2 controllers — agrees" in md
    # 90 % of own final best: cpg GA after 3 and 2 evaluations vs NM 1 and 1; fourier GA 3, 2 vs NM 1, 2
    assert "reaches 90 % of its own final best sooner on 2 of 2 controllers — agrees" in md
    assert "fourier 32% (agrees) of the CPG's best cell" in md
    assert "The best cell (ga + cpg) is ahead of every other by more than its own seed-to-seed" in md
    assert "the best cell here is ga + cpg (5.50 m mean) — agrees" in md
    # push: report GA mean 2.0, tuned CMA-ES 7.0 -> 3.50x, best run 8 m = 1.6 BL/s
    assert "cma-es-tuned, 7.00 m (3.50x, mean of 2) — clearly ahead" in md and "1.600 body lengths per second" in md


def test_missing_runs_are_listed_with_the_command_to_finish_them():
    md = render_markdown(_input(missing=["cmp-x"]))
    assert "Not finished when this report was written (1 runs):** `cmp-x`" in md
    assert command_for(GridConfig(seeds=(0, 1, 2), budget=250)) in md or "modgait experiment" in md


def test_command_for_round_trips_the_grid_settings():
    cmd = command_for(GridConfig(seeds=(0, 1, 2), budget=250, duration_s=7.5, push_methods=("ga-report",)))
    assert cmd == ("modgait experiment --controllers fourier,cpg,lsm --methods ga,nelder-mead,random,cma-es "
                   "--seeds 3 --budget 250 --duration 7.5 --trials 3 --push")
    assert "--seeds 0,4" in command_for(GridConfig(seeds=(0, 4)))


def test_speed_and_quoted_tables(tmp_path):
    assert speed_bl_s(5.0, 10.0, 0.5) == 1.0 and speed_bl_s(None, 10.0, 0.5) is None
    doc = tmp_path / "d.md"
    doc.write_text("# T\n\n## Speed\n\ntext\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\nafter\n## Other\n| z |\n")
    assert quote_table(doc, "speed") == "| a | b |\n|---|---|\n| 1 | 2 |"
    assert quote_table(doc, "missing") is None and quote_table(tmp_path / "none.md", "x") is None


def test_the_hand_made_walk_is_quoted_as_a_yardstick():
    md = render_markdown(_input(reference=(3.0, [3.2, 3.1, 3.0])))
    assert "scores **3.00 m** as one evaluation here (min of trials with seeds 0..2: 3.20, 3.10, 3.00), 0.600 BL/s" in md


def test_long_push_is_compared_at_its_own_budget():
    runs = _runs() + [
        RunHistory("l1", "cpg", "ga-report@720", 0, [1.0, 2.0, 4.0, 4.0]),
        RunHistory("l2", "cpg", "cma-es@720", 0, [1.0, 5.0, 5.0, 9.0]),
    ]
    config = GridConfig(controllers=("fourier", "cpg"), methods=("ga", "nelder-mead"), seeds=(0, 1), budget=3,
                        push_methods=("ga-report", "cma-es-tuned"), long_push=(720, ("ga-report", "cma-es"), (0,)))
    md = render_markdown(ReportInput(config, cell_stats(runs), 0.5, MACHINE))
    assert "| cpg | cma-es@720 | 1 | 9.00 ± 0.00 |" in md
    assert "**Past the report, 720 evaluations** (mean final best): the report's GA (its operators only) reaches 4.00 m" in md
    assert "cma-es@720, 9.00 m (2.25x, mean of 1)" in md
    assert "**Past the report, 3 evaluations** (mean final best)" in md  # the grid-budget comparison stays
    assert "--long-push 720 --long-push-methods ga-report,cma-es --long-push-seeds 1" in md


def test_close_cells_get_a_caveat():
    runs = [RunHistory("a0", "cpg", "ga", 0, [2.0]), RunHistory("a1", "cpg", "ga", 1, [4.0]),
            RunHistory("b0", "fourier", "ga", 0, [2.5]), RunHistory("b1", "fourier", "ga", 1, [2.6])]
    config = GridConfig(controllers=("fourier", "cpg"), methods=("ga",), seeds=(0, 1), budget=1)
    md = render_markdown(ReportInput(config, cell_stats(runs), 0.5, MACHINE))
    assert "**Caveat:** 1 other cell(s) are within one standard deviation (1.41 m) of the best cell's mean" in md
    assert "fourier 85% (agrees)" in md


def test_push_is_judged_on_held_out_figures_when_every_run_has_one():
    """The final best of a lucky run does not win the push: with held-out re-evaluations
    of every run's best vector the verdict uses those."""
    runs = _runs()
    held = {"ga-report": (2.0, 2.2), "cma-es-tuned": (2.1, 2.3)}  # tuned's lead was luck
    for r in runs:
        if r.method in held:
            r.held_out = held[r.method][r.seed]
    stats = cell_stats(runs)
    tuned = next(s for s in stats if s.method == "cma-es-tuned")
    assert tuned.held_out == [2.1, 2.3] and abs(tuned.held_out_mean - 2.2) < 1e-12
    md = render_markdown(ReportInput(_input().config, stats, 0.5, MACHINE))
    assert "(mean held-out distance): the report's GA (its operators only) reaches 2.10 m" in md
    assert "cma-es-tuned, 2.20 m (1.05x, mean of 2) — not a clear win" in md
    assert "| cpg | cma-es-tuned | 2 | 7.00 ± 1.41 | 6.00 … 8.00 | 2.20 ± 0.14 |" in md


def test_the_gif_shows_the_trial_that_scored_the_minimum():
    from modgait.experiment.report import scoring_trial_seed

    run = RunHistory("r", "cpg", "ga", 0, [1.0], best_trial_seeds=[11, 22, 33], best_trial_fitness=[3.0, 2.5, 2.9])
    assert scoring_trial_seed(run) == 22
    assert scoring_trial_seed(RunHistory("r", "cpg", "ga", 0, [1.0], best_trial_seeds=[5])) == 5
