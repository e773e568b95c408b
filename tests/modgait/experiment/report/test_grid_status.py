"""The grid status's compute time: the union of the trials' claim -> result intervals."""

from modgait.experiment.aggregate import busy_seconds
from modgait.experiment.dataset import Run
from modgait.experiment.report.grid_status import compute_spans


def test_compute_time_is_the_union_of_trial_intervals_so_pauses_do_not_count():
    def run(name, trials, meta):
        r = Run(name, "grid", "cpg", "cma-es", "ours", 0, 2, "quadruped", "", {}, {}, {}, 3)
        r.trials, r.meta = trials, meta
        return r

    def trial(start, end, fitness=1.0):
        return {"seed": 1, "fitness": fitness, "wall_time_s": 1.0, "started_at": f"2026-01-01T{start}Z",
                "finished_at": f"2026-01-01T{end}Z"}

    # one run interrupted for an hour between two sittings: one trial before the pause, two
    # after it (overlapping), and a cancelled trial (no fitness) whose span covers the pause
    meta = {"created_at": "2026-01-01T00:00:00Z", "updated_at": "2026-01-01T01:02:00Z"}
    stamped = run("a", [[trial("00:00:00", "00:01:00"), trial("01:00:00", "01:01:00"),
                         trial("01:00:30", "01:02:00"), trial("00:00:30", "01:02:00", fitness=None)]], meta)
    spans, basis = compute_spans([stamped])
    assert busy_seconds(spans) == 60.0 + 120.0 and "pauses between sittings and idle time do not count" in basis
    # an older export without the stamps: the run's whole span, and the text says so
    old = run("b", [[{"seed": 1, "fitness": 1.0, "wall_time_s": 1.0}]], meta)
    spans, basis = compute_spans([old])
    assert busy_seconds(spans) == 62 * 60.0 and basis.endswith("pauses included")
    # a mix: each run by its own rule, and the text counts the unstamped ones
    spans, basis = compute_spans([stamped, old])
    assert len(spans) == 4 and "1 run(s) exported without trial stamps" in basis
