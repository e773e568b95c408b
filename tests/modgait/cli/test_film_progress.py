"""FilmProgress: how far a video being filmed is, on a terminal and in a log."""

from __future__ import annotations

import io

from modgait.cli.film_progress import FilmProgress


def test_a_log_gets_a_line_per_quarter() -> None:
    out = io.StringIO()
    progress = FilmProgress("filming x.mp4", out, live=False)
    for k in range(21):
        progress(k * 1.0, 20.0)
    progress.done()
    lines = out.getvalue().splitlines()
    assert [line.split(" (")[1].split(")")[0] for line in lines] == ["25%", "50%", "75%", "100%"]
    assert lines[0].startswith("filming x.mp4: 5.0 of 20 s simulated (25%)")


def test_a_terminal_line_is_rewritten_and_ended() -> None:
    out = io.StringIO()
    now = [100.0]
    progress = FilmProgress("rendering g.gif", out, live=True, clock=lambda: now[0])
    progress(0.0, 2.0)
    now[0] += 0.1
    progress(0.1, 2.0)  # within 0.2 s of the last update: skipped
    now[0] += 0.3
    progress(1.0, 2.0)
    progress(2.0, 2.0)  # the end is always shown
    progress.done()
    text = out.getvalue()
    assert text.count("\r") == 3 and "0.1 of" not in text
    assert text.endswith("\rrendering g.gif: 2.0 of 2 s simulated (100%) [0s]\n")
