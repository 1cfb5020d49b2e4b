"""matplotlib figures for the notebooks, one submodule per topic (e.g. ``litebot.viz.rotations``)."""

import io


def figure_png(figure, dpi: int = 80) -> bytes:
    """A matplotlib figure rendered to PNG bytes, for a ``widgets.Image`` or a file."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def bare_figure(figsize, rows: int = 0, cols: int = 1, **subplots):
    """A matplotlib ``Figure`` on an Agg canvas, outside pyplot: it never shows itself in a
    notebook, needs no ``plt.close`` and leaves no global state, which is what a panel's redraw
    callback wants.

    Parameters
    ----------
    figsize : (float, float)
        Inches.
    rows, cols : int
        With ``rows`` > 0, ``figure.subplots(rows, cols, **subplots)`` is made too.

    Returns
    -------
    Figure, or (Figure, Axes or array of Axes) when ``rows`` > 0.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize)
    FigureCanvasAgg(figure)
    return (figure, figure.subplots(rows, cols, **subplots)) if rows else figure
