"""What only the legacy optim_server API (``server/legacy.py``) needs of a store.

Kept out of the core contract (``base.Store``): a backend offers it by also implementing
``LegacyStore``. Each vector a legacy client posts is one evaluation (one trial) of a run
named ``optim_problem/optim_run`` whose jobs live in pool ``legacy:<optim_problem>``, so
v1 workers never get them.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from typing import Any

from modgait.protocol.wire import TrialOutcome


class LegacyStore(ABC):
    @abstractmethod
    def legacy_run(self, optim_problem: str, optim_run: int, dimension: int) -> str:
        """Find or create the run behind a legacy ``(optim_problem, optim_run)``. Returns its id."""

    @abstractmethod
    def legacy_next_run_num(self, optim_problem: str) -> int:
        """A run number for ``optim_problem`` not used and not handed out before."""

    @abstractmethod
    def legacy_post_result(self, evaluation_id: str, outcome: TrialOutcome) -> None:
        """Record ``outcome`` (a fitness, or an error: a failed attempt) for every unfinished
        trial of a legacy evaluation (one of a legacy pool), whoever posts it (legacy workers
        have no identity and no lease secret: a forced result); finished trials keep theirs.
        Raises ``NotFound``, also for an evaluation of a v1 run."""


def legacy_key(optim_problem: str, optim_run: int) -> str:
    return json.dumps([optim_problem, optim_run])


LEGACY_POOL_PREFIX = "legacy:"
# the legacy pools, as a LIKE pattern (the prefix has no LIKE wildcard to escape)
LEGACY_POOL_LIKE = f"{LEGACY_POOL_PREFIX}%"


def legacy_pool(optim_problem: str) -> str:
    """Legacy runs of one problem share a job pool: a legacy worker asks per problem."""
    return f"{LEGACY_POOL_PREFIX}{optim_problem}"


def is_legacy_pool(pool: str) -> bool:
    return pool.startswith(LEGACY_POOL_PREFIX)


# the poster of every legacy result (the trial's worker_id)
LEGACY_WORKER = "legacy"


def legacy_run_spec(optim_problem: str, optim_run: int, dimension: int) -> dict[str, Any]:
    """The run that holds the vectors of one legacy (problem, run number): one trial each."""
    return {
        "name": f"{optim_problem}/{optim_run}",
        "problem": {"kind": "legacy", "optim_problem": optim_problem, "optim_run": optim_run},
        "dimension": dimension,
        "algorithm": {"name": "legacy", "options": {}},
        "budget": {"max_evaluations": None, "max_generations": None},
        "trials": 1,
        "aggregate": "min",
        "seed": 0,
    }
