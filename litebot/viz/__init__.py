"""matplotlib figures for the notebooks, one submodule per topic (e.g. ``litebot.viz.rotations``)."""

import io


def figure_png(figure, dpi: int = 80) -> bytes:
    """A matplotlib figure rendered to PNG bytes, for a ``widgets.Image`` or a file."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
