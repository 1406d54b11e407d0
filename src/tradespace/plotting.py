"""The one way figures are made and written: matplotlib without a display, PNG written atomically
(a reader never sees a half-written figure)."""

from __future__ import annotations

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


def save(fig, path: Path | str, dpi: float | None = 110) -> Path:
    """Lay out ``fig``, write it to ``path`` as PNG (``dpi`` None: the figure's own) and close it."""
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    pyplot().close(fig)
    return Path(path)
