"""The modgait task server: Flask API, stores (SQLite, MongoDB), leases, long polls.

Never imports pybullet (problems are validated by the pure ``sim.problem``).
"""

from .app import DEFAULTS, create_app

__all__ = ["DEFAULTS", "create_app"]
