"""modgait: teach simulated modular robots to walk, distributed over many machines.

This package holds what every part shares: the command line (`modgait.cli`), the wire
models of the HTTP contract (`modgait.wire`) and the HTTP client (`modgait.client`).
"""

__version__ = "0.1.0"
