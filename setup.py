"""The one import name: the design card's top-level folders install as modgait's subpackages.

`sim/` is imported as `modgait.sim`, `server/` as `modgait.server` and so on, so a wheel puts
a single top-level name, `modgait`, into site-packages (no `server` or `sim` to collide with a
lab's own modules). Everything else about the package is declared in pyproject.toml.
"""

from setuptools import find_namespace_packages, setup

# the folders that live beside modgait/ in the repository and under it once installed
LAYERS = ("protocol", "sim", "server", "worker", "taskmanager")



def folders(top: str) -> list[str]:
    """`top` and every folder below it (data folders such as the dashboard's static/ too)."""
    return find_namespace_packages(include=[top, f"{top}.*"], exclude=["*.__pycache__"])


package_dir = {"modgait": "modgait"}
packages = folders("modgait")
for layer in LAYERS:
    package_dir[f"modgait.{layer}"] = layer
    packages += [f"modgait.{name}" for name in folders(layer)]

setup(packages=packages, package_dir=package_dir)
