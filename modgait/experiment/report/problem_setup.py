"""The section "Setup": trials, seeds and budgets, whether the CPG's coupling acts, each
controller's problem as stored, and the methods with their resolved options."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from modgait.experiment.dataset import Run
from modgait.experiment.grid import BUDGETS, METHODS
from modgait.experiment.report.data import ReportData, grid_runs, problem_dimension


def setup(data: ReportData) -> list[str]:
    c = data.config
    out = ["## Setup", "",
           f"- robot `{c.robot}`; one evaluation = the **minimum of {c.trials} trials** (the report, ch. 4.1) of "
           f"**{c.duration_s:g} s** simulated after settling, each trial with its own randomised heading, friction, "
           "masses, torques and initial joint angles (docs/sim.md); fitness = planar distance (m) of the core",
           f"- seeds per cell: {', '.join(map(str, c.seeds))} (seed = optimiser seed = trial-seed root); tuning "
           f"seeds {', '.join(map(str, data.tuning_config.seeds))} are disjoint from them",
           "- budgets (evaluations per run): " + ", ".join(f"{k} **{c.budget(k)}**" for k in c.controllers)
           + f". CPG: the report's GA needed 20 generations = {BUDGETS['cpg']} evaluations to converge there "
           "(ch. 5.3.2). Fourier and LSM: the report's simplex converged on Fourier after ~400 evaluations "
           f"(ch. 5.3.1); {BUDGETS['fourier']} is {BUDGETS['fourier'] / 400:g} times that, so a simplex that levels "
           f"off there shows a flat tail after it, and the GA (population 80) gets "
           f"{1 + (BUDGETS['fourier'] - 80) // 40} generations.",
           "- the `ga-report` CPG cell's seed-0 run is the first 720 evaluations of the headline run: same "
           "problem, options and seed, and neither the GA's asks nor the trial seeds (derived from run seed, "
           "evaluation index and trial) depend on the budget; 720 = 48 + 28 × 24 ends on a generation boundary, so "
           "a separate run would repeat them exactly (a test checks this through the server); in "
           "`experiments/evaluations.jsonl.gz` they are written out under the cell's name (key `derived_from` names "
           "the headline run), so every `run` value there is one run",
           *_coupling_lines(data),
           "- **within one controller every method runs on exactly the same problem** (the library defaults "
           "picked by the [tuning pass](#tuning-pass)); the problem of each controller, as stored with its runs:", ""]
    quadruped = [r for r in grid_runs(data) + [r for r in data.runs if r.kind == "headline"]
                 if r.robot == c.robot]
    for controller in c.controllers:
        out += problem_lines(controller, [r for r in quadruped if r.controller == controller])
    out += ["", "Methods (*report* = as the report describes it; *ours* = a modgait variant):", "",
            "| method | origin | optimiser and options (as stored with the runs: every option, defaults included) | "
            "what it is | settings the report does not specify (what we use) |", "|---|---|---|---|---|"]
    algos = {r.method: r.algorithm for r in data.runs if r.kind != "tuning"}
    dims = {r.controller: problem_dimension(r) for r in quadruped}
    for name in c.methods:
        m = METHODS[name]
        resolved = algos.get(name)
        if resolved:
            shown = (f"`{resolved['name']}` `{json.dumps(resolved.get('options', {}), sort_keys=True)}`"
                     + used_values(resolved["name"], resolved.get("options", {}), dims))
        else:
            shown = (f"`{m.algorithm}` `{json.dumps(dict(m.options), sort_keys=True)}` (no run yet: the options "
                     "given, every other one the algorithm's default)")
        out.append(f"| `{name}` | {m.origin} | {shown} | {m.note} | {'; '.join(m.unspecified) or '—'} |")
    return out + [""]


INERT_RAD = 1e-9  # joint targets closer than this: the coupling changes nothing a servo could follow


def _coupling_lines(data: ReportData) -> list[str]:
    """Whether the CPG's coupling acts in the committed runs (modgait.experiment.coupling)."""
    from modgait.experiment.coupling import coupling_check

    check = coupling_check(data.runs)
    if check is None:
        return []
    weights = ", ".join(f"{w:g}" for w in check.weights)
    # a one-off measurement on this data's vectors: its history's, not the report's code
    single = f": {data.history.coupling_single_trials}" if data.history.coupling_single_trials else ""
    if check.max_target_diff_rad >= INERT_RAD:
        return [f"- the CPG's coupling acts: on the first and best vector of each of the {check.runs} finished CPG "
                f"runs, the joint targets of a trial with `coupling_weight` {weights} and with 0 differ by up to "
                f"{check.max_target_diff_rad:.3g} rad (computed by this command, controller only)"]
    return [f"- **the CPG's coupling acts only at rounding level in these runs.** Each trial starts the oscillators locked at their "
            "phase biases (sim/controllers/cpg.py, `reset`: φ(0) = ψ) and with `feedback_gain` 0 nothing perturbs "
            "them, so the coupling term Σ w_ij r_j sin(φ_j − φ_i − φ_ij) stays zero up to rounding: on the first "
            f"and the best vector of each of the {check.runs} finished CPG runs in the data ({check.vectors} "
            f"vectors), the joint targets over a whole trial with `coupling_weight` {weights} and with 0 differ by "
            f"at most {check.max_target_diff_rad:.1e} rad (computed by this command from the committed vectors, "
            "controller only). So under our (attractive) sign, `coupling_weight` changes the joint targets only at "
            "rounding level, and the CPG compared is phase-locked sinusoids with one shared learned frequency, "
            "learned phase lags, amplitudes and offsets, and the smooth onset of the amplitude and offset dynamics. "
            "Single trials can still differ, not systematically but through contact chaos amplifying those "
            f"rounding-level differences{single}. **The report's coupling sign was not "
            "run**, and this check says nothing about it: under that sign the locked state is unstable "
            "(two oscillators: d(φ_i − φ_j − φ_ij)/dt = +2 w r sin(·), see the deviations), so the same "
            "rounding-level differences would grow exponentially at a rate of order 2 w r (about 10-30 per second at "
            "weight 10 and amplitudes of 0.5-1.6 rad), from 1e-13 rad to order 1 within a few seconds of a 20 s "
            "trial, instead of being pulled back: the phase-locked pattern would not hold"]


def problem_lines(controller: str, runs: Sequence[Run]) -> list[str]:
    """The problem of a controller's runs, as stored: every stored form, and whether they are
    one problem once parsed (an absent key is its default)."""
    from modgait.sim.problem import resolved_problem

    if not runs:
        return [f"  - {controller}: no run yet"]
    forms: dict[str, list[Run]] = {}
    for r in runs:
        forms.setdefault(json.dumps(r.problem, sort_keys=True), []).append(r)
    first = next(iter(forms))
    out = [f"  - {controller}: `{first}`"]
    if len(forms) > 1:
        parsed = {json.dumps(resolved_problem(json.loads(f)), sort_keys=True) for f in forms}
        counts = "; ".join(f"{len(rs)} run(s) {_form_difference(json.loads(first), json.loads(f))}"
                           for f, rs in forms.items())
        same = ("the same problem once parsed (sim.problem fills an absent key with its default, here "
                f"`{json.dumps(json.loads(next(iter(parsed))).get('objective'), sort_keys=True)}` for `objective`)"
                if len(parsed) == 1 else "**different problems**")
        out[0] += f" — stored in {len(forms)} forms ({counts}): {same}"
    return out


def _form_difference(base: dict[str, Any], other: dict[str, Any]) -> str:
    keys = sorted(k for k in set(base) | set(other) if base.get(k) != other.get(k))
    if not keys:
        return "as printed"
    return ", ".join(f"without `{k}`" if k not in other else f"with `{k}` {json.dumps(other[k], sort_keys=True)}"
                     for k in keys)


def used_values(algorithm: str, options: dict[str, Any], dims: dict[str, int]) -> str:
    """The values the optimiser used for the options stored as null (defaults that depend on
    the problem's dimension), read from the optimiser built as the task manager builds it."""
    from modgait.taskmanager.optimisers import make_optimiser

    nulls = sorted(k for k, v in options.items() if v is None)
    if not nulls or not dims:
        return ""
    built = {controller: make_optimiser(algorithm, n, 0, options) for controller, n in dims.items()}
    parts = []
    for key in nulls:
        by_value: dict[str, list[str]] = {}
        for controller, n in dims.items():
            opt = built[controller]
            value = getattr(opt, key, None)
            if value is None:
                value = opt.state_summary().get(key)
            shown = "no limit" if value is None and key.startswith("max_") else json.dumps(value)
            by_value.setdefault(shown, []).append(f"{controller}, n = {n}")
        parts.append(f"{key} " + ", ".join(f"{v} ({'; '.join(cs)})" for v, cs in by_value.items()))
    return ("; null = the algorithm's default, resolved per problem when the optimiser is built (values used, "
            "read from the optimiser built as the task manager builds it): " + "; ".join(parts))
