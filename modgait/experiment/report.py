"""docs/results.md: the comparison table, learning curves, best gaits, setup and an honest
comparison with the report (ch. 5.3). `render_markdown` is pure; `write_results` reads
the runs from the server, plots, renders the GIFs and writes the file."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modgait.experiment.aggregate import CellStats, RunHistory, cell_stats
from modgait.experiment.compare import comparison_lines
from modgait.experiment.grid import METHODS, PUSH_METHODS, Cell, GridConfig, cells, label
from modgait.experiment.validate import HELD_OUT_EVALUATIONS
from protocol.client import ApiClient

log = logging.getLogger(__name__)


@dataclass
class ReportInput:
    config: GridConfig
    stats: list[CellStats]
    body_length_m: float
    machine: dict[str, str]
    missing: list[str] = field(default_factory=list)  # names of runs not finished
    wall_s: float | None = None  # time at least one run was active (union of the runs' spans)
    evaluations: int = 0
    trial_wall_s: float | None = None  # mean wall time of one trial on a worker
    workers: int | None = None
    plots: dict[str, str] = field(default_factory=dict)  # controller -> relative path
    gifs: dict[str, tuple[str, float, str]] = field(default_factory=dict)  # controller -> (path, fitness, run)
    quoted: dict[str, str] = field(default_factory=dict)  # title -> markdown table
    command: str = ""
    reference: tuple[float, list[float]] | None = None  # hand-made walk: (min, per-trial fitness)
    controller_defaults: dict[str, dict[str, Any]] = field(default_factory=dict)  # type -> settings


def _fmt(x: float | None, digits: int = 2) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _evals(values: Sequence[int | None]) -> str:
    return ", ".join("—" if v is None else str(v) for v in values)


def speed_bl_s(fitness: float | None, duration_s: float, body_length_m: float) -> float | None:
    """Body lengths per second of a distance covered in one trial's run time."""
    if fitness is None or body_length_m <= 0:
        return None
    return fitness / duration_s / body_length_m


def table(stats: Sequence[CellStats], duration_s: float, body_length_m: float) -> str:
    rows = ["| controller | method | n | final best (m), mean ± std | min … max | held-out (m), mean ± std "
            "| best speed (BL/s) | evals to ½ own best, mean (per seed) | evals to ½ grid best (per seed) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for s in stats:
        best = max(s.finals) if s.finals else None
        held = f"{_fmt(s.held_out_mean)} ± {_fmt(s.held_out_std)}" if s.held_out else "—"
        rows.append(
            f"| {s.controller} | {s.method} | {s.n} | {_fmt(s.final_mean)} ± {_fmt(s.final_std)} "
            f"| {_fmt(min(s.finals) if s.finals else None)} … {_fmt(best)} | {held} "
            f"| {_fmt(speed_bl_s(best, duration_s, body_length_m), 3)} "
            f"| {_fmt(s.half_own_mean, 0)} ({_evals(s.half_own)}) | {_evals(s.half_grid)} |"
        )
    return "\n".join(rows)


def split_stats(stats: Sequence[CellStats], c: GridConfig) -> tuple[list[CellStats], list[CellStats]]:
    """(the main grid's cells, the push comparison's cells: the report's GA and the
    alternatives on the push controller, at the grid budget and at the long-push budget)."""
    base = [s for s in stats if s.method in c.methods and s.method not in PUSH_METHODS]
    push = [s for s in stats if s.controller in c.push_controllers
            and (s.method in ("ga", "cma-es") + PUSH_METHODS or "@" in s.method)]
    if not any(s.method.split("@")[0] in PUSH_METHODS or "@" in s.method for s in push):
        push = []
    return base, push


def command_for(c: GridConfig, *, seeds: int | None = None, budget: int | None = None,
                duration_s: float | None = None, server: str | None = None) -> str:
    """The `modgait experiment` command line of a grid (or of a bigger variant of it)."""
    seed_arg = str(seeds) if seeds is not None else (
        str(len(c.seeds)) if c.seeds == tuple(range(len(c.seeds))) else ",".join(map(str, c.seeds)))
    parts = ["modgait experiment", f"--controllers {','.join(c.controllers)}", f"--methods {','.join(c.methods)}",
             f"--seeds {seed_arg}", f"--budget {budget or c.budget}",
             f"--duration {duration_s or c.duration_s:g}", f"--trials {c.trials}"]
    if c.push_methods:
        parts.append("--push")
    if c.long_push is not None:
        parts.append(f"--long-push {c.long_push[0]} --long-push-methods {','.join(c.long_push[1])} "
                     f"--long-push-seeds {len(c.long_push[2])}")
    if server:
        parts.append(f"--server {server}")
    return " ".join(parts)


def render_markdown(r: ReportInput) -> str:
    c = r.config
    base, push = split_stats(r.stats, c)
    out: list[str] = [
        "# Results: models × learning methods on the quadruped",
        "",
        "Generated by `modgait experiment` (modgait/experiment/); do not edit by hand — rerun",
        "the command instead. Every number below was measured by the runs listed here, through",
        "the real task server (embedded SQLite) and `modgait worker` processes.",
        "",
        "## Setup",
        "",
        f"- robot `{c.robot}` (body length {r.body_length_m:.2f} m: the longest horizontal extent of",
        "  its modules in the straight posture, used for speeds in body lengths per second, BL/s)",
        f"- budget **{c.budget} evaluations** per run; one evaluation = the **minimum of {c.trials} trials**",
        f"  of **{c.duration_s:g} s** simulated (after settling), each trial with its own randomised",
        "  heading, friction, masses, torques and initial joint angles (docs/sim.md)",
        f"- seeds per cell: {', '.join(str(s) for s in c.seeds)} (seed = optimiser seed = trial-seed root)",
        *([("- controllers at the library defaults unless a method below says otherwise: "
            + "; ".join(f"{k} {v}" for k, v in r.controller_defaults.items()))] if r.controller_defaults else []),
        "- methods: " + "; ".join(f"`{m}` = {METHODS[m].describe()}"
                                  for m in dict.fromkeys(c.methods + c.push_methods + (c.long_push[1] if c.long_push else ()))),
        f"- machine: {r.machine.get('cpus')} CPUs ({r.machine.get('cpu_model')}), "
        f"{r.machine.get('system')}, Python {r.machine.get('python')}; report written {r.machine.get('date')}",
    ]
    if r.wall_s is not None:
        rate = r.evaluations / r.wall_s if r.wall_s > 0 else 0.0
        out.append(f"- wall time while runs were active (union of each run's created → finished span, so "
                   f"pauses between sittings do not count): {r.wall_s / 60:.1f} min "
                   f"for {r.evaluations} evaluations ({r.evaluations * c.trials} trials): "
                   f"{rate:.2f} evaluations/s, {rate * 3600:.0f} per hour, "
                   f"{rate * c.trials * c.duration_s:.0f} simulated seconds per wall second "
                   f"on {r.machine.get('cpus')} worker processes")
    if r.trial_wall_s is not None:
        out.append(f"- one {c.duration_s:g} s trial took {r.trial_wall_s:.2f} s of worker wall time on average "
                   "(the best evaluation of every run), on a machine shared with other jobs")
    if r.reference is not None:
        ref, trials = r.reference
        out.append(f"- yardstick: the hand-made CPG walk of docs/sim.md scores **{ref:.2f} m** as one evaluation "
                   f"here (min of trials with seeds 0..{len(trials) - 1}: "
                   + ", ".join(f"{t:.2f}" for t in trials)
                   + f"), {_fmt(speed_bl_s(ref, c.duration_s, r.body_length_m), 3)} BL/s")
    if r.missing:
        out += ["", f"**Not finished when this report was written ({len(r.missing)} runs):** "
                + ", ".join(f"`{n}`" for n in r.missing)
                + ". Rerun the same command to complete them (finished runs are reused)."]
    out += ["", "To reproduce or extend (same names: finished runs are reused, interrupted ones resumed):", "",
            "```", r.command or command_for(c), "```", "",
            "A larger grid on more workers (start `modgait server` and `modgait worker` on every machine "
            "first), e.g.:", "", "```", command_for(c, seeds=5, budget=2000, duration_s=20.0,
                                                   server="http://SERVER:8642") + " -j 12", "```", "",
            "## Final best fitness and evaluations needed", "",
            "Fitness = planar distance (m) the core travelled in one trial, minimum over the trials of "
            "the best evaluation. *Held-out*: each run's best vector evaluated again "
            f"{HELD_OUT_EVALUATIONS} times on trial seeds no run used, each again the minimum of {c.trials} "
            "trials; the mean per run, then mean ± std over seeds. The final best is the luckiest of hundreds "
            "of noisy evaluations and so biased upwards; the held-out score is not. *Evals to ½ own best*: evaluations until the best so far reached half of "
            "that run's final best (how fast a method converges to what it finds). *Evals to ½ grid best*: "
            "until it reached half of the best fitness of the whole grid (— = never).", "",
            table(base, c.duration_s, r.body_length_m), ""]
    out += ["## Learning curves", ""]
    for controller, path in r.plots.items():
        out += [f"![{controller}: best so far vs evaluations]({path})", ""]
    if r.gifs:
        out += ["## Best gait per controller", ""]
        for controller, (path, fitness, run) in r.gifs.items():
            speed = speed_bl_s(fitness, c.duration_s, r.body_length_m)
            out += [f"**{controller}** — best evaluation {fitness:.2f} m in {c.duration_s:g} s, minimum of its "
                    f"trials ({_fmt(speed, 3)} BL/s), run `{run}`; the GIF shows the trial that scored that "
                    "minimum:", "", f"![{controller} best gait]({path})", ""]
    if push:
        shown = dict.fromkeys(s.method.split("@")[0] for s in push)
        out += ["## Push past the report: other settings on the CPG, same budget", "",
                "The tuned defaults come from a tuning pass (`python bench/tune_push.py`, on seeds 100-102, "
                "disjoint from the seeds here; every candidate and its figures in [tuning.md](tuning.md)). "
                "Methods compared:", ""]
        out += [f"- `{m}` = {METHODS[m].describe()}" + (f": {METHODS[m].note}" if METHODS[m].note else "")
                for m in shown if m in METHODS]
        out += ["", "`method@N` rows ran with a budget of N evaluations instead of the grid's (720 = what the "
                "report's GA needed to converge on its CPG, ch. 5.3.2).", "",
                table(push, c.duration_s, r.body_length_m), ""]
    out += ["## Comparison with the report (ch. 5.3)", ""]
    comparison = comparison_lines(base, push, c, r.body_length_m)
    out += comparison[:-2]  # the closing paragraph (blank line + text) goes after the yardstick
    bests = [(max(s.finals), s) for s in r.stats if s.finals]
    if r.reference is not None and bests:
        top, cell = max(bests, key=lambda b: b[0])
        out.append(f"- The best learned evaluation ({cell.method} + {cell.controller}, {top:.2f} m) "
                   f"{'beats' if top > r.reference[0] else 'does not reach'} the hand-made CPG walk "
                   f"({r.reference[0]:.2f} m) under the same min-of-{c.trials} scoring.")
    out += comparison[-2:]
    if r.quoted:
        out += ["", "## What one machine does", ""]
        for title, tab in r.quoted.items():
            out += [title, "", tab, ""]
    return "\n".join(out).rstrip() + "\n"


def write_results(client: ApiClient, config: GridConfig, report_path: Path, out_dir: Path, *,
                  gifs: bool = True, validate: bool = True, info: dict[str, Any] | None = None) -> Path:
    from modgait.experiment.aggregate import body_length_m, busy_seconds
    from modgait.experiment.collect import collect
    from modgait.experiment.machine import machine_info, parse_iso, quote_table
    from modgait.experiment.plots import learning_curves

    info = info or {}
    grid = cells(config)
    got = collect(client, grid, lambda cell: label(cell, config))
    if validate:
        from modgait.experiment.validate import held_out_means

        runs = [h for h in got.histories if h.best_params is not None and h.problem is not None]
        means = held_out_means([(h.run_id, h.seed, h.problem, h.best_params) for h in runs],  # type: ignore[misc]
                               out_dir / "held-out.json", trials=config.trials)
        for h in runs:
            h.held_out = means.get(h.run_id)
    order = {(ctl, m): k for k, (ctl, m) in enumerate(
        (ctl, m) for ctl in config.controllers for m in config.methods + config.push_methods)}
    # "half of the grid's best" refers to the main grid only (not the longer push runs)
    base_bests = [h.best for h in got.histories if h.method in config.methods and h.best is not None]
    stats = sorted(cell_stats(got.histories, max(base_bests) if base_bests else None), key=lambda s: order.get((s.controller, s.method), len(order)))
    problem = grid[0].problem()
    r = ReportInput(config, stats, body_length_m(problem), machine_info(),
                    missing=[c.name for c in got.missing], command=info.get("command", ""))
    from sim.problem import parse_problem

    for controller in config.controllers:
        spec = parse_problem(Cell(controller, "ga", 0, 1, config.duration_s, config.trials, config.robot).problem())
        settings = spec.controller.model_dump(mode="json")  # type: ignore[union-attr]
        settings.pop("type", None)
        r.controller_defaults[controller] = settings
    if "cpg" in config.controllers:
        r.reference = _reference(Cell("cpg", "ga", 0, config.budget, config.duration_s, config.trials,
                                      config.robot).problem(), config.trials)
    spans = [(parse_iso(a), parse_iso(b)) for a, b in got.spans]
    known = [(a.timestamp(), b.timestamp()) for a, b in spans if a and b]
    if known:
        r.wall_s = busy_seconds(known)
    r.evaluations = sum(len(h.fitness) for h in got.histories)
    walls = [w for h in got.histories for w in h.trial_wall_s]
    r.trial_wall_s = sum(walls) / len(walls) if walls else None
    rel = Path(os.path.relpath(out_dir, report_path.parent))
    base, push = split_stats(stats, config)
    for controller in config.controllers:
        mine = [s for s in base if s.controller == controller]
        if mine:
            learning_curves(controller, mine, out_dir / f"curves-{controller}.png")
            r.plots[controller] = str(rel / f"curves-{controller}.png")
    if push:
        pc = config.push_controllers[0]
        learning_curves(pc, [s for s in push if s.controller == pc], out_dir / f"curves-{pc}-push.png",
                        title=f"quadruped, {pc}: the report's GA vs other settings (mean over seeds)")
        r.plots[f"{pc} (push)"] = str(rel / f"curves-{pc}-push.png")
    if gifs:
        for controller in config.controllers:
            best = _best_run([h for h in got.histories if h.controller == controller])
            if best is None or best.best_params is None:
                continue
            path = out_dir / f"best-{controller}.gif"
            _render(best.problem or problem, best, path)
            r.gifs[controller] = (str(rel / path.name), float(best.best or 0.0), best.name)
    root = Path(__file__).resolve().parents[2]
    sim_table = quote_table(root / "docs" / "sim.md", "Speed")
    if sim_table:
        r.quoted["Simulation throughput, quoted from docs/sim.md (`python bench/sim_speed.py`, "
                 "20 s quadruped trials):"] = sim_table
    e2e = quote_table(root / "docs" / "workers.md", "end-to-end") or quote_table(root / "docs" / "workers.md",
                                                                                "overhead")
    if e2e:
        r.quoted["Server overhead, quoted from docs/workers.md (`python bench/end_to_end.py`):"] = e2e
    report_path.parent.mkdir(parents=True, exist_ok=True)
    report_path.write_text(render_markdown(r))
    return report_path


def _reference(problem: dict[str, Any], trials: int) -> tuple[float, list[float]]:
    """The hand-made four-beat CPG walk of docs/sim.md (sim.gaits): a yardstick for what
    the learned gaits reach."""
    import sim
    from sim.gaits import quadruped_cpg_walk

    walk = quadruped_cpg_walk(sim.parse_problem(problem).controller)  # type: ignore[union-attr]
    fitness, results = sim.evaluate_min(problem, walk, seeds=list(range(trials)))
    return float(fitness), [float(t.fitness) for t in results]


def _best_run(histories: Sequence[RunHistory]) -> RunHistory | None:
    ranked = [h for h in histories if h.best is not None]
    return max(ranked, key=lambda h: h.best or 0.0) if ranked else None


def scoring_trial_seed(run: RunHistory) -> int:
    """The seed of the best evaluation's lowest trial: the one its min-of-N fitness is."""
    scored = [(f, s) for f, s in zip(run.best_trial_fitness, run.best_trial_seeds, strict=False)
              if f is not None]
    if scored:
        return min(scored)[1]
    return run.best_trial_seeds[0] if run.best_trial_seeds else 0


def _render(problem: dict[str, Any], run: RunHistory, path: Path) -> None:
    import sim

    seed = scoring_trial_seed(run)
    path.parent.mkdir(parents=True, exist_ok=True)
    # small and short enough to commit: 240x180, 8 frames per simulated second
    sim.render_gif(problem, run.best_params or [], seed, path, width=240, height=180, fps=8.0)
    log.info("rendered %s (run %s, seed %d)", path, run.run_id, seed)
