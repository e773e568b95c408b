"""Learning-curve plots (matplotlib, imported only here and only when plotting)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from modgait.experiment.aggregate import CellStats

_COLOURS = {"ga-report": "#1f77b4", "nm-report": "#d62728", "ga-floor": "#17becf", "nm-spec": "#ff7f0e",
            "random": "#7f7f7f", "cma-es": "#2ca02c"}


def learning_curves(controller: str, stats: Sequence[CellStats], out_path: Path, *,
                    title: str | None = None) -> Path:
    """One PNG: best-so-far fitness vs evaluations, one line per method (mean over seeds,
    shaded between the worst and the best seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=80)
    try:
        for cell in stats:
            mean, low, high = cell.mean_curve()
            x = np.arange(1, len(mean) + 1)
            # the report's methods solid, ours dashed
            colour = _COLOURS.get(cell.method)
            style = "-" if cell.method.endswith("-report") else "--"
            ax.plot(x, mean, style, label=f"{cell.method} (n={cell.n})", color=colour, linewidth=1.6)
            if cell.n > 1:
                ax.fill_between(x, low, high, color=colour, alpha=0.15, linewidth=0)
        ax.set_xlabel("evaluations (each the min of its trials)")
        ax.set_ylabel("best fitness so far (m)")
        ax.set_title(title or f"quadruped, {controller}: best so far (mean over seeds, band = min..max)")
        ax.title.set_fontsize(9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
        fig.tight_layout()
        out_path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_path)
    finally:
        plt.close(fig)
    return out_path
