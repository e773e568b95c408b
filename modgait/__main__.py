"""``python -m modgait``: the ``modgait`` command without the console script on PATH
(a lab machine's venv not activated, or a subprocess that must use this interpreter)."""

from modgait.cli import main

if __name__ == "__main__":
    main(prog_name="modgait")
