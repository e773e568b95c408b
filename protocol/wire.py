"""Pydantic models of the v1 wire contract (``docs/api.md``), shared by server and clients.

Request models are strict (no string-to-number coercion, no booleans for numbers),
forbid unknown fields and refuse non-finite numbers; the server validates every body with
them, and ``/api/v1/openapi.json`` is generated from them, so the document and the
validation cannot drift: a rule across fields (PATCH needs a field, a result needs exactly
one of fitness and error) is written into the model's schema next to its check. Response
models describe what the server sends.

The problem inside a run is validated by ``sim.problem.parse_problem`` (it knows robots and
controllers); here it is a JSON object.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StringConstraints,
    field_validator,
    model_validator,
)

from .status import EvalStatusName, RunStatusName, ValidationStatusName

# -------------------------------------------------------------------- limits
MAX_BATCH = 10_000  # vectors in one POST .../evaluations
MAX_WAIT_IDS = 10_000  # ids in one evaluations/wait
MAX_JOBS_PER_CLAIM = 100
MAX_WAIT_S = 30.0  # jobs/claim long poll cap
MAX_TIMEOUT_S = 60.0  # evaluations/wait long poll cap
MAX_TRIALS = 20
MAX_SEED = 2**31 - 1
MAX_ERROR_CHARS = 4000
MAX_FAILURES_EXAMINED = 2000  # failed evaluations GET /runs/{id}/failures reads to count errors
MAX_METRICS_BYTES = 64 * 1024  # per trial; a 200-point path (what sim records) is ~6 KB
# a result body: its metrics (twice, for whitespace and escapes) and the other fields
MAX_RESULT_BODY_BYTES = 2 * MAX_METRICS_BYTES + 16 * 1024
# bytes of JSON text allowed per parameter in a batch post: a double's longest repr (24)
# with its comma and some indentation
BATCH_BYTES_PER_NUMBER = 32
MAX_INT = 2**63 - 1  # SQLite INTEGER and BSON int64: larger ints would crash the store (500)
MAX_GENERATION = 1_000_000  # far beyond any run's; a bound, so generation + 1 never overflows
MAX_OBJECTIVES = 3  # objectives of one multi-objective run (a problem's "objectives": 2 to 3)

RunStatus = RunStatusName
EvalStatus = EvalStatusName
TrialStatus = EvalStatusName
Aggregate = Literal["min", "mean", "max", "median"]
# Optimisers, controllers and objectives are plugins (entry points, ``sim.plugins``): the
# wire only checks a name's form; the server checks it against what is installed (400
# ``unknown_plugin`` naming the installed ones)
PLUGIN_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"
PluginName = Annotated[str, StringConstraints(pattern=PLUGIN_NAME_PATTERN)]
# what a run requires of a worker and a worker advertises: "controller:cpg", "objective:distance"
PluginRef = Annotated[str, StringConstraints(pattern=r"^(optimiser|controller|objective):[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")]
MAX_PLUGINS = 1000
AlgorithmName = PluginName
EvalSort = Literal["index", "fitness", "-fitness"]
ExportFormat = Literal["csv", "jsonl"]
# "summary": evaluations without their trials' metrics (a locomotion trial's ground track
# is most of an evaluation's size); everything else, trial fitness/seed/status included
EvalFields = Literal["full", "summary"]

ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}$"
# evaluations/{evaluation_id} and evaluations/wait are siblings: "wait" is no evaluation id,
# so GET /evaluations/wait is a 405 (Allow: POST), not a lookup of an evaluation "wait"
EVALUATION_ID_PATTERN = r"^(?!wait$)[A-Za-z0-9_-]{1,64}$"
Id = Annotated[str, StringConstraints(pattern=ID_PATTERN)]
WorkerId = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9._:@-]{1,128}$")]
# the secret of one lease (the server makes 43 URL-safe characters; any length here may match none)
LeaseToken = Annotated[
    str,
    StringConstraints(pattern=r"^[A-Za-z0-9_-]{1,128}$"),
    Field(description="the secret of the lease, from the claim's Job; proves the poster holds it"),
]
BatchKey = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9._:-]{1,128}$")]
# Page cursors are positions, written as text so that their grammar is the document's
# pattern: every string that matches names a position (server.store.common reads them).
# A number is what Python's repr writes (a value too large for a double is +-infinity, a
# position before or after everything); "n" is "no fitness".
CURSOR_NUMBER = r"-?[0-9]{1,17}(?:\.[0-9]{1,20})?(?:e[+-]?[0-9]{1,3})?"
RUN_CURSOR_PATTERN = rf"^({CURSOR_NUMBER})~([A-Za-z0-9_-]{{1,64}})$"  # created_at ~ id
EVAL_CURSOR_PATTERN = rf"^(n|{CURSOR_NUMBER})~([0-9]{{1,18}})$"  # fitness ~ index
WORKER_CURSOR_PATTERN = rf"^({CURSOR_NUMBER})~([A-Za-z0-9._:@-]{{1,128}})$"  # last_seen ~ worker_id
RunCursor = Annotated[str, StringConstraints(pattern=RUN_CURSOR_PATTERN)]
WorkerCursor = Annotated[str, StringConstraints(pattern=WORKER_CURSOR_PATTERN)]
EvalCursor = Annotated[str, StringConstraints(pattern=EVAL_CURSOR_PATTERN)]
ARTIFACT_NAME_PATTERN = r"^[A-Za-z0-9._-]{1,64}$"
ARTIFACT_TYPES = ("image/gif", "image/png", "text/csv", "application/json")
LEGACY_PROBLEM_PATTERN = r"^[A-Za-z0-9._:-]{1,128}$"
Vector = Annotated[list[float], Field(min_length=1, max_length=100_000)]
# docs/api.md: all parameters live in [-1, 1]; the controller maps them to physical values.
UnitVector = Annotated[
    list[Annotated[float, Field(ge=-1.0, le=1.0)]], Field(min_length=1, max_length=100_000)
]


def _integral(value: Any) -> Any:
    """JSON Schema's ``integer`` is a value, not a spelling: ``32.0`` is the integer 32."""
    if isinstance(value, float) and value.is_integer() and abs(value) <= MAX_INT:
        return int(value)
    return value


def Int(ge: int, le: int) -> Any:  # noqa: N802 - used as a type: Int(1, 100)
    """An integer of a request body in [ge, le]: no booleans, no strings, but 32.0 (see
    ``_integral``). The bounds come before the validator so the schema shows them."""
    return Annotated[int, Field(ge=ge, le=le), BeforeValidator(_integral)]


def _storable_number(item: Any, where: str) -> Any:
    if isinstance(item, float) and not math.isfinite(item):
        raise ValueError(f"{where} must hold only finite numbers")
    if isinstance(item, int) and not isinstance(item, bool) and not -MAX_INT - 1 <= item <= MAX_INT:
        try:
            return float(item)
        except OverflowError:
            raise ValueError(f"{where} must hold only numbers within a double's range") from None
    return item


def storable_json(value: Any, where: str = "value") -> Any:
    """A JSON structure as the stores can hold it: an integer beyond 64 bits (which neither
    SQLite nor BSON stores) becomes the nearest double, as most JSON readers would read it,
    so every finite JSON number is accepted, as the document says. Raises ValueError for
    NaN or an infinity (or an integer too large even for a double). Containers are fixed
    in place, with a stack rather than recursion (a deeply nested body must not crash)."""
    value = _storable_number(value, where)
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, dict | list):
            keys = item.keys() if isinstance(item, dict) else range(len(item))
            for key in keys:
                item[key] = _storable_number(item[key], where)
                stack.append(item[key])
    return value


def _given(*names: str, exactly_one: bool) -> Callable[[dict[str, Any]], None]:
    """The JSON schema of a rule over optional fields that a model validator checks: at
    least one (``anyOf``) or exactly one (``oneOf``) of ``names`` is given and not null.
    Each branch repeats its field's own schema, so a generator reading only the branch
    still writes valid values."""

    def extra(schema: dict[str, Any]) -> None:
        props = schema["properties"]
        branches = []
        for name in names:
            alternatives = [a for a in props[name].get("anyOf", [props[name]]) if a.get("type") != "null"]
            own = alternatives[0] if len(alternatives) == 1 else {"anyOf": alternatives}
            branch = {"required": [name], "properties": {name: own}}
            if exactly_one:  # the others absent or null
                branch["properties"].update({other: {"type": "null"} for other in names if other != name})
            branches.append(branch)
        schema["oneOf" if exactly_one else "anyOf"] = branches

    return extra


class _Body(BaseModel):
    """Request bodies: strict types, unknown fields refused, finite numbers only."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class _Query(BaseModel):
    """Query strings: values arrive as text, so numbers are parsed (lax), nothing unknown."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class _Out(BaseModel):
    """Responses: the listed fields; servers may add more."""

    model_config = ConfigDict(extra="allow")


# ------------------------------------------------------------------- errors
class ErrorDetail(_Out):
    code: str = Field(description="snake_case error code, e.g. invalid_body, not_found, lease_lost")
    message: str = Field(description="a human sentence")
    details: Any = None


class ErrorResponse(_Out):
    error: ErrorDetail


# --------------------------------------------------------------------- runs
# The default optimiser: the one experiments/results.md shows learning best (CMA-ES led on every
# controller of the models x methods grid of 2026-12-13; docs/optimisers.md, "Default").
# One place: the API, `modgait optimise` and the demo.
DEFAULT_ALGORITHM = "cma-es"


class AlgorithmSpec(_Body):
    name: AlgorithmName = Field(DEFAULT_ALGORITHM, description="an installed optimiser plugin (entry-point group modgait.optimisers)")
    options: dict[str, Any] = Field(default_factory=dict, description="optimiser options, validated by the plugin's options model (see docs/optimisers)")

    @field_validator("options")
    @classmethod
    def _finite(cls, value: dict[str, Any]) -> dict[str, Any]:
        return storable_json(value, "options")


class BudgetSpec(_Body):
    max_evaluations: Int(1, MAX_INT) | None = None
    max_generations: Int(1, MAX_INT) | None = None


class RunCreate(_Body):
    name: Annotated[str, StringConstraints(min_length=1, max_length=200)] | None = None
    problem: dict[str, Any] = Field(description="a locomotion or benchmark problem (see Problem)")
    algorithm: AlgorithmSpec = Field(default_factory=AlgorithmSpec)
    budget: BudgetSpec = Field(default_factory=BudgetSpec)
    trials: Int(1, MAX_TRIALS) = 3
    aggregate: Aggregate = "min"
    seed: Int(0, MAX_SEED) | None = None


# A run's tags, note and archive flag: what people keep about a run (the store never reads
# them to schedule work). A tag is a word a filter can match exactly (no spaces, no "$" or
# ".": never taken for a query operator or a field path).
TAG_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_:+-]{0,39}$"
MAX_TAGS = 20
MAX_NOTE_CHARS = 4000
Tag = Annotated[str, StringConstraints(pattern=TAG_PATTERN)]


def run_tags(tags: list[str]) -> list[str]:
    """A run's tags as stored: each matching ``TAG_PATTERN``, at most ``MAX_TAGS`` distinct
    ones, sorted. Raises ValueError naming the first bad tag (the API's 400 and the
    store's ``InvalidArgument`` both come from here)."""
    for tag in tags:
        if not isinstance(tag, str) or not re.match(TAG_PATTERN, tag):
            raise ValueError(f"tag {str(tag)[:60]!r} is not 1-40 letters, digits and _ : + - (starting with a letter or digit)")
    distinct = sorted(set(tags))
    if len(distinct) > MAX_TAGS:
        raise ValueError(f"{len(distinct)} tags; a run has at most {MAX_TAGS}")
    return distinct


def run_note(note: str) -> str:
    """A run's note as stored (``""``: none). Raises ValueError past ``MAX_NOTE_CHARS``."""
    if not isinstance(note, str) or len(note) > MAX_NOTE_CHARS:
        raise ValueError(f"the note must be a string of at most {MAX_NOTE_CHARS} characters")
    return note


class RunPatch(_Body):
    model_config = ConfigDict(
        json_schema_extra=_given("status", "generation", "tags", "note", "archived", exactly_one=False)
    )

    status: RunStatus | None = None
    generation: Int(0, MAX_GENERATION) | None = None
    tags: Annotated[list[Tag], Field(max_length=MAX_TAGS)] | None = Field(
        default=None, description=f"the run's tags, replacing its old ones ([] clears them); at most {MAX_TAGS}, "
        "each 1-40 letters, digits and _ : + -; stored sorted, without duplicates")
    note: Annotated[str, StringConstraints(max_length=MAX_NOTE_CHARS)] | None = Field(
        default=None, description=f"the run's note, replacing the old one (\"\" clears it); at most {MAX_NOTE_CHARS} characters")
    archived: bool | None = Field(
        default=None, description="true: hide the run from the default run list (GET /runs?archived=true shows it); false: show it again")

    @field_validator("tags")
    @classmethod
    def _tags(cls, value: list[str] | None) -> list[str] | None:
        return None if value is None else run_tags(value)

    @model_validator(mode="after")
    def _something(self) -> RunPatch:
        if all(getattr(self, name) is None for name in ("status", "generation", "tags", "note", "archived")):
            raise ValueError("give status, generation, tags, note and/or archived")
        return self

    def labels(self) -> dict[str, Any]:
        """The tags, note and archived flag given (what ``Store.label_run`` changes)."""
        return {name: getattr(self, name) for name in ("tags", "note", "archived") if getattr(self, name) is not None}


class RunDelete(_Query):
    confirm: Id = Field(description="the run's id again: a delete removes the run and everything of it for good")


class RunDeleted(_Out):
    deleted: list[str] = Field(description="the ids of the runs removed: the run's, then its validation runs'")


class RunCounts(_Out):
    pending: int
    running: int
    done: int
    failed: int
    cancelled: int = Field(default=0, description="listed only when non-zero (a cancelled or failed run)")
    pruned: int = Field(default=0, description="listed only when non-zero (a run whose batches set prune_below)")


class BestRef(_Out):
    evaluation_id: str
    fitness: float
    params: list[float]


class ObjectiveName(_Out):
    name: str = Field(description="the objective plugin: distance, energy, distance-per-joule, ...")
    unit: str | None = Field(description="unit of its values (m, J), or null")


class ParameterName(_Out):
    name: str = Field(description="what the coordinate controls, e.g. frequency, amplitude.core/left/right#0")
    unit: str | None = Field(description="unit of the physical value the coordinate maps to (rad, Hz), or null")


class Run(_Out):
    id: str
    name: str
    status: RunStatus
    problem: dict[str, Any]
    dimension: int
    algorithm: dict[str, Any]
    budget: dict[str, Any]
    trials: int
    aggregate: Aggregate
    seed: int
    generation: int
    counts: RunCounts
    best: BestRef | None
    requires: list[str] = Field(default_factory=list, description='"kind:name" plugins a worker needs to run this run\'s trials')
    validates: str | None = Field(default=None, description="a validation run (held-out trials): the id of the run it validates")
    environment: dict[str, Any] | None = Field(
        default=None, description="versions of modgait, pybullet and each plugin's package on the server when the run was created"
    )
    parameters: list[ParameterName] | None = Field(
        default=None,
        description="one name per coordinate of the run's parameter vectors, in order (from its controller; "
        "p0, p1, ... when it names none); the vectors themselves stay positional. In the run's own document "
        "(GET/PATCH /runs/{run_id}, POST /runs), not in the list",
    )
    fitness_unit: str | None = Field(
        default=None, description="unit of the fitness (its objective's: m for distance, m/J for distance-per-joule), or null"
    )
    objectives: list[ObjectiveName] | None = Field(
        default=None,
        description="a multi-objective run's objectives, in the order of every fitnesses list (the first is the one "
        "fitness, best and history follow); absent for a single-objective run",
    )
    tags: list[str] = Field(default_factory=list, description="the run's tags, sorted (PATCH sets them)")
    note: str = Field(default="", description='the run\'s note ("": none)')
    archived: bool = Field(default=False, description="hidden from the default run list")
    created_at: str
    updated_at: str


# ---------------------------------------------------------------- validations
MAX_VALIDATION_TOP = 100
MAX_VALIDATION_TRIALS = 100
MAX_PATCH_DEPTH = 16  # levels of objects in a validation's problem patch
HELD_OUT = "held-out"  # the algorithm name of a validation run, and the batch key of its one batch
ValidationStatus = ValidationStatusName


class ValidationCreate(_Body):
    top: Int(1, MAX_VALIDATION_TOP) = Field(default=1, description="validate the run's best `top` done evaluations")
    trials: Int(1, MAX_VALIDATION_TRIALS) | None = Field(
        default=None, description="held-out trials per vector, a multiple of the run's trials (default: 3 evaluations' worth)"
    )
    problem_patch: dict[str, Any] = Field(
        default_factory=dict,
        description="merged into the run's problem for this validation (objects key by key, other values replace; "
        "no nulls), e.g. {\"sim\": {\"terrain\": {\"type\": \"rough\", \"height_m\": 0.025}}}: the vectors held out on "
        "other ground. The result must be a valid problem of the same kind and dimension (else 400 invalid_problem). "
        "Default {}: the run's own problem",
    )

    @field_validator("problem_patch")
    @classmethod
    def _storable(cls, value: dict[str, Any]) -> dict[str, Any]:
        stack = [(value, 1)]
        while stack:  # a problem is a few levels deep; a patch nested deeper is no patch of one
            item, depth = stack.pop()
            if depth > MAX_PATCH_DEPTH:
                raise ValueError(f"nested deeper than {MAX_PATCH_DEPTH} levels")
            stack += [(v, depth + 1) for v in item.values() if isinstance(v, dict)] if isinstance(item, dict) else []
        return storable_json(value, "problem_patch")  # type: ignore[no-any-return]


class HeldOutVector(_Out):
    rank: int = Field(description="1: the run's best evaluation, 2: the next, ...")
    evaluation_id: str = Field(description="the run's evaluation that was validated")
    index: int
    fitness: float = Field(description="its fitness in the run (training, biased upwards by selection)")
    params: list[float]
    evaluations: list[str] = Field(description="its held-out evaluations, in the validation run")
    trials: list[float | None] = Field(description="held-out trial fitnesses, in order (null: not done)")
    trial_seeds: list[int] = Field(description="their trial seeds, in the same order")
    scores: list[float | None] = Field(description="each held-out evaluation's fitness (the run's aggregate of its trials)")
    score: float | None = Field(description="the mean of scores once every held-out evaluation is done: the held-out score")
    status: ValidationStatus
    fitnesses: list[float] | None = Field(
        default=None, description="a multi-objective run's vector: its training value of each objective (absent otherwise)"
    )
    objective_scores: list[float | None] | None = Field(
        default=None,
        description="a multi-objective run's vector: each objective's held-out score, as score is the first's "
        "(null until done; absent otherwise)",
    )


class Validation(_Out):
    id: str = Field(description="the validation run's id: its held-out evaluations and trials are a run's")
    run_id: str = Field(description="the run validated")
    top: int
    trials: int = Field(description="held-out trials per vector")
    trials_per_evaluation: int
    seed: int = Field(description="the validation run's seed: protocol.seeds.held_out_run_seed of the run's")
    problem_patch: dict[str, Any] = Field(
        default_factory=dict,
        description="the patch its problem is the run's with ({}: the run's own problem; GET /runs/{id} of the "
        "validation run has the problem simulated)",
    )
    status: ValidationStatus
    vectors: list[HeldOutVector]
    created_at: str


class ValidationList(_Out):
    validations: list[Validation]


class RunList(_Out):
    runs: list[Run]
    next_cursor: str | None


class RunsQuery(_Query):
    status: RunStatus | None = None
    tag: Tag | None = Field(default=None, description="only runs with this tag")
    archived: bool = Field(default=False, description="list archived runs too (they are left out by default)")
    limit: Annotated[int, Field(ge=1, le=1000)] = 100
    cursor: RunCursor | None = Field(default=None, description="next_cursor of the previous page")


class ParameterImportance(_Out):
    name: str = Field(description="the parameter's name (Run.parameters)")
    unit: str | None
    index: int = Field(description="its coordinate in the parameter vectors")
    importance: float = Field(description="its share of the score's variance (fANOVA); the importances sum to 1")


MIN_IMPORTANCE_EVALUATIONS = 20  # fewer done evaluations: 409 too_few_evaluations
MAX_IMPORTANCE_EVALUATIONS = 1000  # the first this many done evaluations (by index) are used (bench/importance.py)


class Importance(_Out):
    method: str = Field(description="how the importances were computed: optuna's FanovaImportanceEvaluator (a seeded random forest)")
    evaluations: int = Field(description=f"done evaluations the importances were computed from (the first {MAX_IMPORTANCE_EVALUATIONS} by index)")
    done: int = Field(description="done evaluations of the run")
    seed: int = Field(description="the forest's seed (the run's): the same evaluations give the same importances")
    parameters: list[ParameterImportance] = Field(description="most important first")


class HistoryRow(_Out):
    generation: int
    evaluations: int = Field(description="done evaluations in this generation")
    best: float
    mean: float
    median: float
    worst: float
    best_so_far: float


class History(_Out):
    generations: list[HistoryRow]


class ErrorCount(_Out):
    message: str = Field(description="the first line of the trials' error (the exception and its message)")
    trials: int = Field(description="failed trials with this message")
    evaluations: int = Field(description="failed evaluations with at least one such trial")
    example_evaluation_id: str = Field(description="the first such evaluation, by index")


class Failures(_Out):
    failed: int = Field(description="the run's failed evaluations (counts.failed)")
    examined: int = Field(description="failed evaluations read for the counts (the first MAX_FAILURES_EXAMINED by index)")
    errors: list[ErrorCount] = Field(description="errors by message, most frequent first")


class FrontPoint(_Out):
    evaluation_id: str
    index: int
    generation: int
    fitnesses: list[float] = Field(description="the evaluation's value of each objective, in the run's order")
    front: bool = Field(description="no other done evaluation of the run dominates it")


class Front(_Out):
    objectives: list[ObjectiveName]
    evaluations: int = Field(description="done evaluations with every objective's value (the points)")
    front_size: int = Field(description="points on the non-dominated front")
    points: list[FrontPoint] = Field(description="every done evaluation, by index")


class ExportQuery(_Query):
    format: ExportFormat = "jsonl"


# -------------------------------------------------------------- evaluations
def batch_body_bytes(dimension: int) -> int:
    """The most bytes a batch post for a run of ``dimension`` needs: ``MAX_BATCH`` vectors
    of it. A longer body cannot be valid, so it is refused unread (not parsed first)."""
    return 4096 + MAX_BATCH * (dimension * BATCH_BYTES_PER_NUMBER + 8)


class EvaluationsCreate(_Body):
    generation: Int(0, MAX_GENERATION) = 0
    batch_key: BatchKey | None = None
    params: Annotated[list[UnitVector], Field(min_length=1, max_length=MAX_BATCH)]
    prune_below: float | None = Field(
        default=None,
        description="runs with aggregate min only: an evaluation is pruned (its remaining trials skipped) once one of its"
        " trials scores strictly below this finite number; a re-post keeps the batch's first value",
    )


class IdList(_Out):
    ids: list[str]


class Trial(_Out):
    job_id: str
    trial: int
    seed: int
    status: TrialStatus
    fitness: float | None
    fitnesses: list[float] | None = Field(default=None, description="a multi-objective run's done trial: each objective's value")
    worker_id: str | None
    attempts: int
    metrics: dict[str, Any] | None = Field(default=None, description="what the worker sent; left out with fields=summary")
    error: str | None = None
    started_at: str | None
    finished_at: str | None


class Evaluation(_Out):
    id: str
    run_id: str
    generation: int
    index: int
    params: list[float]
    status: EvalStatus
    fitness: float | None = Field(description="the run's aggregate of the trials; null unless done")
    fitnesses: list[float] | None = Field(
        default=None,
        description="a multi-objective run's done evaluation: the run's aggregate of each objective over its trials "
        "(each on its own: min of 3 is each objective's worst trial); absent for a single-objective run",
    )
    upper_bound: float | None = Field(
        default=None, description="of a pruned evaluation: the min of the trials run, which its fitness could not exceed"
    )
    prune_below: float | None = Field(default=None, description="the threshold its batch was posted with, or null")
    trials: list[Trial]


class EvaluationList(_Out):
    evaluations: list[Evaluation]
    next_cursor: str | None


class EvaluationsQuery(_Query):
    generation: Annotated[int, Field(ge=0, le=MAX_GENERATION)] | None = None
    status: EvalStatus | None = None
    sort: EvalSort = "index"
    limit: Annotated[int, Field(ge=1, le=1000)] = 100
    cursor: EvalCursor | None = Field(default=None, description="next_cursor of the previous page")
    fields: EvalFields = Field(default="full", description="summary: leave out trials[].metrics")


class WaitRequest(_Body):
    ids: Annotated[list[Id], Field(min_length=1, max_length=MAX_WAIT_IDS)]
    timeout_s: Annotated[float, Field(ge=0)] = Field(
        default=MAX_TIMEOUT_S / 2, description=f"seconds to wait at most (capped at {MAX_TIMEOUT_S:g})"
    )
    fields: EvalFields = Field(default="full", description="summary: leave out trials[].metrics of the done ones")


class WaitResponse(_Out):
    done: list[Evaluation] = Field(description="the finished (done, failed, pruned or cancelled) evaluations")
    pending: list[str]
    retry_after_s: float | None = Field(
        default=None, description="set when the server answered early because it is busy: wait this long"
    )


# --------------------------------------------------------------------- jobs
class ClaimRequest(_Body):
    worker_id: WorkerId
    max_jobs: Int(1, MAX_JOBS_PER_CLAIM) = 1
    wait_s: Annotated[float, Field(ge=0)] = Field(
        default=0.0, description=f"seconds to wait for work (capped at {MAX_WAIT_S:g})"
    )
    run_id: Id | None = None
    host: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9._:-]{1,128}$")] | None = None
    plugins: Annotated[list[PluginRef], Field(max_length=MAX_PLUGINS)] | None = Field(
        default=None,
        description='"kind:name" plugins this worker can run (controllers, objectives); it is handed '
        "only jobs of runs whose requires are all among them; left out: any job",
    )


class Job(_Out):
    job_id: str
    run_id: str
    evaluation_id: str
    trial: int
    seed: int
    params: list[float]
    problem: dict[str, Any]
    attempt: int
    lease_expires_at: str
    lease_token: str = Field(
        description="this lease's secret: send it with every heartbeat and the result; a new one each claim"
    )
    prune_below: float | None = Field(
        default=None,
        description="its evaluation's threshold, or null: once one trial of the evaluation scores below it the server"
        " cancels the others (a result of theirs is answered accepted: false), so a worker skips those it holds",
    )


class ClaimResponse(_Out):
    jobs: list[Job]
    retry_after_s: float | None = Field(
        default=None, description="set when the server answered early because it is busy: wait this long"
    )


class HeartbeatRequest(_Body):
    worker_id: WorkerId
    lease_token: LeaseToken


class HeartbeatResponse(_Out):
    lease_expires_at: str


class TrialOutcome(_Body):
    """A trial's outcome: a finite ``fitness`` (with optional metrics) or an ``error``.

    The one value a result travels as: validated here at the boundary, handed by the API to
    the store as it is (``Store.post_result``), and applied there by ``server.store.rules``.
    """

    # frozen: the store applies the very object the API validated, so nothing may change it on the way
    model_config = ConfigDict(frozen=True, json_schema_extra=_given("fitness", "error", exactly_one=True))

    fitness: float | None = None
    fitnesses: Annotated[list[float], Field(min_length=2, max_length=MAX_OBJECTIVES)] | None = Field(
        default=None,
        description="a multi-objective run's trial: every objective's value, in the run's order (maximised); "
        "fitness is the first of them. Left out for a single-objective run. A done trial's result whose values are "
        "not one per objective of its run is refused (invalid_fitnesses): nothing is stored, the lease is kept",
    )
    metrics: dict[str, Any] | None = None
    wall_time_s: Annotated[float, Field(ge=0)] | None = None
    error: Annotated[str, StringConstraints(min_length=1, max_length=MAX_ERROR_CHARS)] | None = None

    @field_validator("metrics")
    @classmethod
    def _finite(cls, value: dict[str, Any] | None) -> dict[str, Any] | None:
        if value is not None and len(json.dumps(value, separators=(",", ":"))) > MAX_METRICS_BYTES:
            raise ValueError(f"metrics are limited to {MAX_METRICS_BYTES} bytes of JSON")
        return storable_json(value, "metrics")

    @model_validator(mode="after")
    def _one_outcome(self) -> TrialOutcome:
        if (self.fitness is None) == (self.error is None):
            raise ValueError("give exactly one of fitness and error")
        if self.fitnesses is not None and (self.fitness is None or self.fitnesses[0] != self.fitness):
            raise ValueError("fitnesses: its first value is the fitness (give both, the first equal to fitness)")
        return self


class ResultRequest(TrialOutcome):
    worker_id: WorkerId
    lease_token: LeaseToken


class ResultItem(TrialOutcome):
    job_id: Id
    lease_token: LeaseToken


class ResultsRequest(_Body):
    """Extension: several results of one worker in one request (one store transaction)."""

    worker_id: WorkerId
    results: Annotated[list[ResultItem], Field(min_length=1, max_length=MAX_JOBS_PER_CLAIM)]


# the code of a result whose fitnesses do not fit its run (400 for one result, an item's
# outcome in a batch): nothing stored, the lease kept, so the worker may post it corrected
INVALID_FITNESSES = "invalid_fitnesses"


class ItemError(_Out):
    code: str = Field(description=f"not_found, lease_lost or {INVALID_FITNESSES}")
    message: str


class ResultOutcome(_Out):
    job_id: str
    accepted: bool
    error: ItemError | None = Field(
        description=f"not_found or lease_lost for this item (it can never be stored), or {INVALID_FITNESSES}: its "
        "fitnesses are not one value per objective of its run (none for a single-objective run), the message says "
        "what the run expects; nothing of it is stored and its lease is kept, so a corrected result may follow. "
        "null otherwise"
    )


class ResultsResponse(_Out):
    results: list[ResultOutcome]


class ResultResponse(_Out):
    accepted: bool


class Worker(_Out):
    worker_id: str
    host: str | None
    last_seen: str
    jobs_done: int
    jobs_failed: int
    alive: bool
    current_job: str | None
    running_jobs: int
    plugins: list[str] | None = Field(default=None, description='"kind:name" plugins it advertised at its last claim')
    exited_at: str | None = Field(
        default=None, description="when it said it stops (a clean exit), if it has not been seen since"
    )


class WorkerExit(_Body):
    worker_id: WorkerId


class WaitingRun(_Out):
    run_id: str
    name: str
    pending: int = Field(description="evaluations waiting")
    requires: list[str]
    missing: list[str] = Field(description="required plugins that no live worker advertises")


class WorkersQuery(_Query):
    limit: Annotated[int, Field(ge=1, le=1000)] = 1000
    cursor: WorkerCursor | None = Field(default=None, description="next_cursor of the previous page")


class WorkerList(_Out):
    workers: list[Worker]
    next_cursor: str | None = Field(default=None, description="the next page's cursor; null on the last page")
    waiting: list[WaitingRun] = Field(
        default_factory=list, description="open runs with waiting work that no live worker can run, and why"
    )


# ---------------------------------------------------------------- artifacts
class Artifact(_Out):
    name: str
    content_type: str
    size: int
    created_at: str


class ArtifactList(_Out):
    artifacts: list[Artifact]


# ------------------------------------------------------------------ service
class Health(_Out):
    status: Literal["ok", "unavailable"]
    store: str
    auth: bool
    version: str


# ------------------------------------------------------------------- legacy
class LegacyPostParams(_Body):
    params: Vector
    optim_problem: Annotated[str, StringConstraints(pattern=LEGACY_PROBLEM_PATTERN)]
    optim_run: Int(0, MAX_INT) = 0


REQUEST_MODELS: tuple[type[BaseModel], ...] = (
    RunCreate, RunPatch, EvaluationsCreate, WaitRequest, ClaimRequest, HeartbeatRequest, ResultRequest,
    ResultsRequest, WorkerExit, ValidationCreate,
)  # fmt: skip
RESPONSE_MODELS: tuple[type[BaseModel], ...] = (
    ErrorResponse, Run, RunList, RunDeleted, History, Failures, Front, Importance, IdList, Evaluation, EvaluationList,
    WaitResponse, ClaimResponse,
    HeartbeatResponse, ResultResponse, ResultsResponse, Worker, WorkerList, Artifact, ArtifactList, Health,
    Validation, ValidationList,
)  # fmt: skip
