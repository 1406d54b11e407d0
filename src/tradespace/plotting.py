"""The one way figures are made and written: matplotlib without a display, PNG written atomically
(a reader never sees a half-written figure)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tradespace.atomic import atomic_write


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (imported on first use: it is slow)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def import_libraries() -> None:
    """Import the figure libraries (matplotlib's pyplot and plotly's graph objects: about 1.8 s),
    for a command to do while it would otherwise wait (a trade study's side thread,
    :func:`tradespace.mission.pareto.run`); nothing is drawn."""
    pyplot()
    import plotly.graph_objects  # noqa: F401  (the HTML report's interactive figures)


@dataclass(frozen=True)
class Margins:
    """Fixed figure margins and gaps between subplots, inches: what a figure drawn on every run
    (the trade study's) uses instead of ``tight_layout``, whose measuring pass draws the figure a
    second time (measured: 1.3 of the study's 2.7 s of figures)."""

    left: float = 0.8
    bottom: float = 0.55
    right: float = 0.15
    top: float = 0.35
    wgap: float = 1.0
    hgap: float = 0.75

    def apply(self, fig) -> None:
        """Place ``fig``'s grid of subplots with these margins (converted to figure fractions)."""
        w, h = fig.get_size_inches()
        rows, cols = (
            fig.axes[0].get_subplotspec().get_gridspec().get_geometry() if fig.axes else (1, 1)
        )
        ax_w = (w - self.left - self.right - (cols - 1) * self.wgap) / cols
        ax_h = (h - self.bottom - self.top - (rows - 1) * self.hgap) / rows
        fig.subplots_adjust(
            left=self.left / w,
            right=1 - self.right / w,
            bottom=self.bottom / h,
            top=1 - self.top / h,
            wspace=self.wgap / ax_w,
            hspace=self.hgap / ax_h,
        )


def save(fig, path: Path | str, dpi: float | None = 110, margins: Margins | None = None) -> Path:
    """Lay out ``fig`` (``margins``: fixed ones; default ``tight_layout``), write it to ``path`` as
    PNG (``dpi`` None: the figure's own) and close it."""
    if margins is None:
        fig.tight_layout()
    else:
        margins.apply(fig)
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    pyplot().close(fig)
    return Path(path)
