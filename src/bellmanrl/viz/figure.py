"""The one way bellmanrl makes and saves a figure: a Matplotlib ``Figure`` on the Agg canvas.

No ``pyplot``: nothing opens a window, no global figure state leaks between calls, figures
can be made from worker threads and on machines without a display, and a figure is freed
when its last reference goes.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["new_figure", "save_figure"]


def new_figure(width: float, height: float, layout: str | None = "constrained") -> Figure:
    """A ``width x height`` inch figure on the Agg canvas, laid out by ``layout`` (Matplotlib's engines)."""
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, parent folders created) and return the path.

    The file is replaced atomically: a command killed while saving leaves the old figure or the
    new one, never a truncated image.
    """
    import io

    from bellmanrl.atomicfiles import atomic_write_bytes
    from bellmanrl.paths import IMAGE_SUFFIXES, check_output_file

    path = check_output_file(path, "figure", IMAGE_SUFFIXES)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fig.canvas is None or not hasattr(fig.canvas, "print_figure"):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix[1:].lower(), dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())
    return path
