"""modgait: teach simulated modular robots to walk, distributed over many machines.

This package is the top of the package graph: the command line (`modgait.cli`) and the
models x methods experiment application (`modgait.experiment`). Nothing below imports it;
the shared wire models and client live in `modgait.protocol`. The folders `protocol/`,
`sim/`, `server/`, `worker/` and `taskmanager/` beside this one install as its subpackages
(setup.py).
"""

from modgait.protocol import __version__

__all__ = ["__version__"]
