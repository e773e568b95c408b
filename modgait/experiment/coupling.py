"""Whether the CPG's coupling acts in the committed runs: the joint targets a run's vectors
give with its coupling weight against the same vectors with the coupling switched off.

sim/controllers/cpg.py starts every trial with the phases locked at their biases, and
without sensory feedback (feedback_gain 0) nothing perturbs them, so the coupling term
sum_j w r_j sin(phi_j - phi_i - phi_ij) is zero up to rounding: the report says so, with
the figures computed here from the committed vectors (controller only, no physics)."""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from modgait.experiment.dataset import Run


@dataclass(frozen=True)
class CouplingCheck:
    vectors: int  # vectors checked (first and best of each run)
    runs: int
    max_target_diff_rad: float  # largest |target(w) - target(0)| over every control period of a trial
    weights: tuple[float, ...]  # the coupling weights the runs used


def coupling_check(runs: Sequence[Run]) -> CouplingCheck | None:
    """The finished CPG runs without feedback: first and best vector of each, one trial's
    worth of control periods (duration_s x control_hz periods of 1/control_hz)."""
    from modgait.sim.controllers.registry import make_controller
    from modgait.sim.problem import parse_problem

    mine = [r for r in runs if r.finished and r.problem.get("controller", {}).get("type") == "cpg"
            and float(r.problem["controller"].get("feedback_gain", 0.0)) == 0.0 and r.best_params is not None]
    if not mine:
        return None
    worst, vectors, weights = 0.0, 0, set()
    seen: set[str] = set()
    for run in mine:
        sim = run.problem["sim"]
        periods = np.full(int(round(float(sim["duration_s"]) * float(sim["control_hz"]))), 1.0 / float(sim["control_hz"]))
        off = copy.deepcopy(run.problem)
        off["controller"]["coupling_weight"] = 0.0
        on_p, off_p = parse_problem(run.problem), parse_problem(off)
        weights.add(float(run.problem["controller"].get("coupling_weight", 0.0)))
        for params in (run.params[0], run.best_params):
            key = json.dumps([run.problem, params], sort_keys=True)
            if key in seen:
                continue  # the same vector on the same problem (e.g. a run and a prefix of it)
            seen.add(key)
            targets = []
            for prob in (on_p, off_p):
                controller = make_controller(prob.controller, params, prob.layout)
                controller.initial_targets()
                targets.append(controller.plan_targets(periods))
            worst = max(worst, float(np.max(np.abs(targets[0] - targets[1]))))
            vectors += 1
    return CouplingCheck(vectors, len(mine), worst, tuple(sorted(weights)))
