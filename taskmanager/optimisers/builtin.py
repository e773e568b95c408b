"""The built-in optimisers as plugin objects, registered through modgait's own entry points
(``[project.entry-points."modgait.optimisers"]`` in pyproject.toml), exactly as a third-party
package registers its own (see ``sim.plugins``). Each is its ``ALGORITHMS`` entry, so a class,
options model and summary are written once."""

from __future__ import annotations

from modgait.sim.plugins import OptimiserPlugin

from . import ALGORITHMS


def _plugin(name: str) -> OptimiserPlugin:
    algorithm = ALGORITHMS[name]
    return OptimiserPlugin(algorithm.cls, algorithm.options_model, algorithm.summary)


ga = _plugin("ga")
nelder_mead = _plugin("nelder-mead")
random_search = _plugin("random")
cma_es = _plugin("cma-es")
screened_cma_es = _plugin("screened-cma-es")
