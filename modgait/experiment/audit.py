"""Re-simulate a random sample of the committed trials and compare them bit for bit.

The committed data claims that each stored trial fitness (and a multi-objective run's
trial's value of every objective) is what ``sim.evaluate(problem, params, seed)`` gives. A trial is fully determined by those three, so anyone can check the
claim without a server: draw trials at random from ``evaluations.jsonl.gz`` (and from the
held-out records), simulate them again and compare. Any difference means the data was not
made by this code (a changed simulator, a wrong export, an edited file); runs computed by
checkouts at different commits stay comparable only while this holds.

The optimiser replay (``replay``) checks the other half of the claim, without simulating:
that each run's vectors are exactly what its algorithm (name and stored options) with its
seed asks when told the stored fitnesses in order, batch after batch, as the task manager's
driver asked them (the same optimiser, taskmanager.driver.run_optimiser, driven by the
driver's own loop, taskmanager.asktell.BudgetLoop: the same budget cut, stops and told values).
A vector edited, reordered or moved to another generation, or a run exported under the
wrong seed or options, makes the asks diverge at that evaluation.

Float for float holds only on the arithmetic the data was made with: numpy picks its BLAS
kernel by CPU, and another kernel rounds matrix products otherwise (4e-16 to 5e-10 on the
committed runs). So a replay accepts asks equal to SAME_VECTOR_ATOL, the bound the task
manager's own resume check uses, says which runs matched only to rounding, and names the
CPU and kernel it ran on (platform_identity). Rounding can also grow: a CMA-ES whose
eigendecomposition meets a near tie takes another branch, and its replay then leaves the
stored run for good; such a run is checkable only on the data's kind of kernel.
"""

from __future__ import annotations

import functools
import logging
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modgait.experiment import dataset
from modgait.offline import TrialPool, trial_values

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StoredTrial:
    """One trial as committed: where it is and what it claims."""

    where: str  # "run NAME evaluation I trial T" or "held-out RUN trial T"
    problem: dict[str, Any]
    params: list[float]
    seed: int
    fitness: float
    run: str = ""
    evaluation: int | None = None  # None: a held-out trial
    trial: int = 0
    # a multi-objective run's trial: every objective's value as committed, and their names
    fitnesses: tuple[float, ...] | None = None
    objectives: tuple[str, ...] = ()


@dataclass(frozen=True)
class Mismatch:
    """A committed trial that its re-simulation does not repeat: the claim, the fitness
    simulated here and, for a multi-objective trial, each objective whose value differs
    as (objective, committed, simulated)."""

    trial: StoredTrial
    fitness: float
    objectives: tuple[tuple[str, float, float | None], ...] = ()


def compare(trial: StoredTrial, fitness: float, fitnesses: Sequence[float] | None) -> Mismatch | None:
    """`trial` re-simulated (its fitness and, multi-objective, every objective's value):
    None when it repeats bit for bit, on its fitness and on every objective it committed."""
    differ: list[tuple[str, float, float | None]] = []
    if trial.fitnesses is not None:
        again = list(fitnesses or [])
        for k, value in enumerate(trial.fitnesses):
            here = again[k] if k < len(again) else None
            if here != value:
                differ.append((trial.objectives[k] if k < len(trial.objectives) else f"objective {k}", value, here))
    if fitness == trial.fitness and not differ:
        return None
    return Mismatch(trial, fitness, tuple(differ))


@dataclass
class AuditResult:
    checked: list[StoredTrial] = field(default_factory=list)
    mismatches: list[Mismatch] = field(default_factory=list)
    per_run: int = 0  # the first `per_run` of `checked` are the per-run draw, the rest the random sample
    runs_in_data: int = 0  # runs with evaluation trials in the data audited

    @property
    def ok(self) -> bool:
        return bool(self.checked) and not self.mismatches


def stored_trials(directory: Path) -> list[StoredTrial]:
    """Every committed trial with a fitness, in file order: the evaluations' trials, then
    the trials of the held-out records the report uses (read once, as the report reads them)."""
    from modgait.sim.problem import stored_objectives

    runs = _committed_runs(directory)
    out: list[StoredTrial] = []
    for run in runs:
        if run.meta.get("derived_from"):
            continue  # the first evaluations of another run: its trials are that run's
        names = tuple(o["name"] for o in stored_objectives(run.problem) or [])
        for index, (params, trials) in enumerate(zip(run.params, run.trials, strict=True)):
            for t, trial in enumerate(trials):
                if trial.get("fitness") is not None and trial.get("seed") is not None:
                    values = trial.get("fitnesses")
                    out.append(StoredTrial(f"run {run.name} evaluation {index} trial {t}", run.problem, params,
                                           int(trial["seed"]), float(trial["fitness"]), run.name, index, t,
                                           None if values is None else tuple(float(v) for v in values), names))
    for run in runs:
        record = run.held_out
        if record:
            out += _held_out_trials(run, record)
    return out


def _held_out_trials(run: Any, record: dict[str, Any]) -> list[StoredTrial]:
    """A held-out record's trials: on the run's own problem, then on each of a study's other
    grounds (the run's problem patched as its validation was: ``sim.problem.patched_problem``)."""
    from modgait.sim.problem import patched_problem

    params = [float(x) for x in record["params"]]
    out = [StoredTrial(f"held-out {run.name} trial {t}", run.problem, params, int(seed), float(fit), run.name, None, t)
           for t, (seed, fit) in enumerate(zip(record.get("trial_seeds") or [], record.get("trial_fitness") or [],
                                               strict=True))]
    for ground, fields in sorted((record.get("grounds") or {}).items()):
        if fields.get("validation") is not None and fields.get("validation") == record.get("validation"):
            continue  # the run's own problem: its trials are the record's own, listed above
        problem = patched_problem(run.problem, fields["problem_patch"])
        out += [StoredTrial(f"held-out {run.name} on {ground} trial {t}", problem, params, int(seed), float(fit),
                            run.name, None, t)
                for t, (seed, fit) in enumerate(zip(fields["trial_seeds"], fields["trial_fitness"], strict=True))]
    return out


def draw(trials: Sequence[StoredTrial], n: int, seed: int) -> list[StoredTrial]:
    """`n` distinct trials (all of them if there are fewer), drawn with their own RNG so the
    same data, `n` and `seed` always audit the same trials."""
    unique = list({(t.seed, tuple(t.params), str(t.problem)): t for t in trials}.values())
    return random.Random(seed).sample(unique, min(n, len(unique)))


def draw_per_run(trials: Sequence[StoredTrial], k: int, seed: int) -> list[StoredTrial]:
    """`k` distinct evaluation trials of EVERY run (all of a run's if it has fewer), each run
    drawn with its own RNG (seeded by `seed` and the run's name), so the same data, `k` and
    `seed` always audit the same trials, and whichever commit computed a run, it is checked."""
    by_run: dict[str, list[StoredTrial]] = {}
    for t in trials:
        if t.evaluation is not None:
            by_run.setdefault(t.run, []).append(t)
    out: list[StoredTrial] = []
    for run, mine in by_run.items():
        out += random.Random(f"{seed}:{run}").sample(mine, min(k, len(mine)))
    return out


def choose(trials: Sequence[StoredTrial], *, sample: int, per_run: int, seed: int) -> list[StoredTrial]:
    """`per_run` trials of every run, then `sample` more drawn uniformly from the rest
    (evaluations and held-out records alike)."""
    return [t for part in choose_parts(trials, sample=sample, per_run=per_run, seed=seed).values() for t in part]


def choose_parts(trials: Sequence[StoredTrial], *, sample: int, per_run: int,
                 seed: int) -> dict[str, list[StoredTrial]]:
    """`choose`'s two parts, by how they were drawn: "per-run" and "sample" (the record
    says which trial came from which, so the report can say exactly what was checked)."""
    picked = draw_per_run(trials, per_run, seed) if per_run else []
    taken = {id(t) for t in picked}
    rest = [t for t in trials if id(t) not in taken]
    return {"per-run": picked, "sample": draw(rest, sample, seed) if sample else []}


def audit(directory: Path, *, sample: int = 50, seed: int = 0, procs: int = 1, per_run: int = 0) -> AuditResult:
    """Re-simulate committed trials of `directory` (local process pool of `procs`): `per_run`
    of every run (stratified) and `sample` drawn at random."""
    trials = stored_trials(directory)
    parts = choose_parts(trials, sample=sample, per_run=per_run, seed=seed)
    chosen = parts["per-run"] + parts["sample"]
    log.info("re-simulating %d committed trials on %d local processes", len(chosen), procs)
    with TrialPool(procs) as pool:
        values = [v for task in pool.map([(t.problem, t.params, [t.seed]) for t in chosen], trial_values) for v in task]
    result = AuditResult(checked=chosen, per_run=len(parts["per-run"]),
                         runs_in_data=len({t.run for t in trials if t.evaluation is not None}))
    for trial, (fit, fitnesses) in zip(chosen, values, strict=True):
        mismatch = compare(trial, fit, fitnesses)
        if mismatch is not None:
            result.mismatches.append(mismatch)
    return result


RECORD = "audit.json"  # experiments/audit.json: what the last audits checked (write_record)

# pyproject's packages: the code that simulates, drives the optimisers and exports the data;
# a change to any of their tracked files since the commit makes the checkout dirty
CODE_PACKAGES = ("protocol", "sim", "server", "worker", "taskmanager", "modgait")


def code_identity(root: Path | None = None) -> dict[str, Any]:
    """Which code made a record: the git commit of the checkout this package runs from
    (`root`, default the directory above the package) and the tracked files of
    CODE_PACKAGES changed since ("dirty", "changed"), or {"commit": "unknown"} when the
    package is not in a git checkout of its own (an installed copy, no git, a file tree
    without its .git), never an error. Stored so the report can print it without git."""
    import subprocess

    root = (root or Path(__file__).resolve().parents[2]).resolve()

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "--no-optional-locks", "-C", str(root), *args], capture_output=True, text=True, timeout=60,
                                  check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout if done.returncode == 0 else None

    top, head = git("rev-parse", "--show-toplevel"), git("rev-parse", "HEAD")
    # a copy installed inside some other repository (a venv in a checkout) is not that repository's code
    if top is None or head is None or Path(top.strip()).resolve() != root:
        return {"commit": "unknown"}
    status = git("status", "--porcelain", "-z", "--untracked-files=no", "--", *CODE_PACKAGES)
    if status is None:
        return {"commit": head.strip(), "dirty": None, "changed": []}
    changed, entries = [], iter(status.split("\0"))
    for entry in entries:
        if entry:
            changed.append(entry[3:])
            if entry[0] in "RC":
                next(entries, None)  # a rename's or copy's source path follows its own entry
    return {"commit": head.strip(), "dirty": bool(changed), "changed": sorted(changed)}


def data_fingerprint(directory: Path) -> dict[str, str]:
    """sha256 of the committed inputs, so a record says which data it checked."""
    import hashlib

    return {name: hashlib.sha256((directory / name).read_bytes()).hexdigest()
            for name in (dataset.EVALUATIONS, dataset.HELD_OUT) if (directory / name).exists()}


def resimulation_record(directory: Path, result: AuditResult, *, sample: int, per_run: int, seed: int,
                        code: dict[str, Any] | None = None) -> dict[str, Any]:
    """What was re-simulated, trial by trial (with the part it was drawn in: "per-run" or
    "sample"), the counts the report cites, and which code did it (code_identity)."""
    differ = {id(m.trial): m for m in result.mismatches}

    def objectives(t: StoredTrial) -> dict[str, Any]:
        # a multi-objective trial's objectives that differ (only for one: every other
        # trial's entry keeps its keys)
        if t.fitnesses is None:
            return {}
        found = differ[id(t)].objectives if id(t) in differ else ()
        return {"objectives_differ": [{"objective": name, "stored": value, "resimulated": here}
                                      for name, value, here in found]}

    return {
        "options": {"sample": sample, "per_run": per_run, "seed": seed},
        "data": data_fingerprint(directory),
        "code": code if code is not None else code_identity(), "platform": platform_identity(),
        "trials": [{"run": t.run, "evaluation": t.evaluation, "trial": t.trial, "seed": t.seed,
                    "stored": t.fitness, "resimulated": differ[id(t)].fitness if id(t) in differ else t.fitness,
                    "equal": id(t) not in differ, **objectives(t),
                    "drawn": "per-run" if k < result.per_run else "sample"}
                   for k, t in enumerate(result.checked)],
        "summary": {"trials": len(result.checked), "differ": len(result.mismatches),
                    "runs": len({t.run for t in result.checked if t.evaluation is not None}),
                    "runs_in_data": result.runs_in_data,
                    "held_out_trials": sum(1 for t in result.checked if t.evaluation is None)},
    }


def replay_record(directory: Path, results: Sequence[Replay], code: dict[str, Any] | None = None, *,
                  exact: bool = False) -> dict[str, Any]:
    return {"data": data_fingerprint(directory), "code": code if code is not None else code_identity(),
            "platform": platform_identity(), "options": {"exact": exact},
            "runs": [{"run": r.run, "algorithm": r.algorithm, "evaluations": r.evaluations, "checked": r.checked,
                      "mismatch": r.mismatch, "why": r.why, "max_abs_diff": r.max_abs_diff} for r in results],
            "summary": {"runs": len(results), "differ": sum(1 for r in results if not r.ok),
                        "exact": sum(1 for r in results if r.exact),
                        "rounding": sum(1 for r in results if r.ok and not r.exact),
                        "vectors": sum(r.checked for r in results)}}


def write_record(path: Path, key: str, value: dict[str, Any]) -> None:
    """Set `key` ("resimulation" or "replay") of the JSON record at `path`, keeping the other."""
    import json

    record = json.loads(path.read_text()) if path.exists() else {}
    record[key] = value
    path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


@dataclass(frozen=True)
class Replay:
    """One run's optimiser replay: how many stored vectors it asked again, and the first
    evaluation where the stored history leaves what the optimiser asks (None: none)."""

    run: str
    algorithm: str
    evaluations: int  # stored evaluations of the run
    checked: int  # of them asked again, equal to the stored vector
    mismatch: int | None = None  # index of the first evaluation that does not fit
    why: str = ""
    derived_from: str = ""  # a run made of another's first evaluations (grid.split_prefix_runs)
    max_abs_diff: float = 0.0  # largest |asked - stored| of the vectors asked again (0: float for float)

    @property
    def ok(self) -> bool:
        return self.mismatch is None

    @property
    def exact(self) -> bool:
        """Every vector asked again float for float (not only to rounding)."""
        return self.ok and self.max_abs_diff == 0.0


def replay_run(run: dataset.Run) -> Replay:
    """Ask `run`'s optimiser again, batch after batch, and tell it the stored fitnesses
    (``taskmanager.replay.replay_history``, what the driver's resume checks too).

    The wire and both stores carry params as JSON, whose floats round-trip exactly, so on
    the data's own arithmetic an asked vector (as the driver posts it:
    ``np.asarray(v, dtype=float).tolist()``) equals the stored one float for float; on
    another BLAS kernel it may only agree to rounding, which is accepted to SAME_VECTOR_ATOL
    (the driver's resume bound) and recorded as ``max_abs_diff``. Each batch must also carry the
    generation number it was posted under. A batch with evaluations still open at export
    (pending/running) is compared but not told, so it must be the run's last stored one."""
    from modgait.sim.problem import ProblemError, parse_problem
    from modgait.taskmanager.asktell import BudgetLoop
    from modgait.taskmanager.driver import run_optimiser
    from modgait.taskmanager.optimisers import OptimiserError
    from modgait.taskmanager.replay import StoredHistory, replay_history

    n = len(run.params)

    def result(checked: int, at: int | None = None, why: str = "", worst: float = 0.0) -> Replay:
        return Replay(run.name, str(run.algorithm.get("name")), n, checked, at, why,
                      str(run.meta.get("derived_from") or ""), worst)

    try:
        dimension = parse_problem(run.problem).dimension
        optimiser = run_optimiser({"algorithm": run.algorithm, "dimension": dimension, "seed": run.seed})
    except (ProblemError, ValueError, OptimiserError) as err:  # OptionsError, bad dimension/seed: ValueErrors
        return result(0, 0 if n else None, f"its optimiser cannot be rebuilt: {err}")
    # a run record has an evaluation budget only, so "generations" cannot stop the loop
    replayed = replay_history(BudgetLoop(optimiser, max_evaluations=run.budget),
                              StoredHistory(run.params, run.fitness, run.statuses, run.generations, run.upper_bounds,
                                            run.fitnesses))
    return result(replayed.checked, replayed.mismatch, replayed.why, replayed.max_abs_diff)


def platform_identity() -> dict[str, Any]:
    """Which arithmetic a replay ran on: float-for-float asks hold only on the BLAS kernel
    the data was made with, which numpy's OpenBLAS picks by CPU (OPENBLAS_CORETYPE overrides)."""
    return dict(_platform())


@functools.cache  # fixed for the process: read /proc and ask OpenBLAS once
def _platform() -> dict[str, Any]:
    import platform

    import numpy as np

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            cpu = next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"machine": platform.machine(), "cpu": cpu, "numpy": np.__version__, "blas_core": _blas_core()}


def _blas_core() -> str | None:
    """The kernel numpy's bundled OpenBLAS runs (e.g. "Haswell", "SkylakeX"); None if unknown."""
    import ctypes

    import numpy  # noqa: F401  (loads the BLAS library whose kernel is asked)

    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            libraries = sorted({line.split()[-1] for line in maps if "openblas" in line.lower() and "/" in line})
    except OSError:
        return None
    for path in libraries:
        try:
            library = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            corename = getattr(library, symbol, None)
            if corename is not None:
                corename.restype = ctypes.c_char_p
                name = corename()
                return name.decode() if name else None
    return None


def replay(directory: Path, progress: Callable[[int, int, Replay], None] | None = None) -> list[Replay]:
    """Replay the optimiser of every committed run of `directory` (dataset.load: grid,
    headline, tuning and separate runs, and the runs derived from a prefix of another,
    which must replay like that prefix). `progress(i, total, replay)` after each run."""
    runs = _committed_runs(directory)
    out: list[Replay] = []
    for i, run in enumerate(runs):
        out.append(replay_run(run))
        if progress is not None:
            progress(i + 1, len(runs), out[-1])
    return out


def _committed_runs(directory: Path) -> list[dataset.Run]:
    """The runs of `directory` as the report reads them; none when nothing was exported."""
    return dataset.load(directory) if (directory / dataset.EVALUATIONS).exists() else []
