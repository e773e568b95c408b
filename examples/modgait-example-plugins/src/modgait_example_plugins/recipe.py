"""``example-careful-climb``: a named recipe, the hill climber with a smaller first step.

Contract (``modgait.recipes``, docs/plugins.md): any object with ``algorithm`` (an installed
optimiser's name) and ``summary`` (one line, shown by ``modgait plugins``), and optionally
``options`` (that optimiser's options), ``budget`` (evaluations) and ``controller`` with
``controller_options`` (a change to the problem, for problems with that controller only).
A user's explicit ``--algorithm``, ``-o`` and ``--budget`` win over the recipe's. It needs
nothing of modgait at import time: a plain namespace will do.
"""

from __future__ import annotations

from types import SimpleNamespace

plugin = SimpleNamespace(
    algorithm="example-hill-climber",
    summary="the example hill climber with a first step of 0.1 and 16 mutants a generation, 400 evaluations; "
    "the problem is left as given",
    options={"step": 0.1, "batch_size": 16},
    budget=400,
)
