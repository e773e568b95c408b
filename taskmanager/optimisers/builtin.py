"""The built-in optimisers as plugin objects, registered through modgait's own entry points
(``[project.entry-points."modgait.optimisers"]`` in pyproject.toml), exactly as a third-party
package registers its own (see ``sim.plugins``)."""

from __future__ import annotations

from sim.plugins import OptimiserPlugin

from .cmaes import CMAES, CMAESOptions
from .ga import GAOptions, GeneticAlgorithm
from .nelder_mead import NelderMead, NelderMeadOptions
from .random_search import RandomSearch, RandomSearchOptions
from .screened import ScreenedCMAES, ScreenedCMAESOptions

ga = OptimiserPlugin(GeneticAlgorithm, GAOptions, "Genetic algorithm of the report.")
nelder_mead = OptimiserPlugin(NelderMead, NelderMeadOptions, "Batched downhill simplex with restarts.")
random_search = OptimiserPlugin(RandomSearch, RandomSearchOptions, "Uniform random search.")
cma_es = OptimiserPlugin(CMAES, CMAESOptions, "CMA-ES (pycma) with optional IPOP restarts.")
screened_cma_es = OptimiserPlugin(
    ScreenedCMAES, ScreenedCMAESOptions, "CMA-ES descent, a uniform screen of chosen coordinates, a refinement."
)
