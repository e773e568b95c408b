"""`python -m experiments.fast_gaits COMMAND`, from the repository's root (see cli.py)."""

from .cli import main

main()
