"""The figure factory of every plot: bare matplotlib figures (no pyplot state, no
backend switch) that save as PNG and show themselves in Jupyter."""

from __future__ import annotations

import functools
import io
import sys


class _Figures:
    """``subplots`` as in pyplot, on a bare :class:`matplotlib.figure.Figure`.

    No pyplot state and no backend switch: the figure is saved (PNG through the Agg
    renderer) whatever backend the session uses, headless or inline in Jupyter, and is
    freed with its last reference. It shows itself in Jupyter as a PNG when it is a cell's
    value, whether or not the session imported pyplot. Its layout engine is matplotlib's
    tight layout, run once each time the figure is drawn (saved, shown or grabbed as a
    movie frame), so no figure function lays it out itself.
    """

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, **kwargs):
        fig = _shown_figure()(figsize=figsize, layout="tight")
        return fig, fig.subplots(nrows, ncols, **kwargs)


@functools.cache
def _shown_figure():
    from matplotlib.figure import Figure

    class ShownFigure(Figure):
        """A figure that Jupyter displays through its PNG representation."""

        def _repr_png_(self):
            buffer = io.BytesIO()
            self.savefig(buffer, format="png", bbox_inches="tight")
            return buffer.getvalue()

    return ShownFigure


def _agg():
    """The figure factory of the plots that are saved to files (:class:`_Figures`)."""
    return _Figures


def save(fig_or_ax, path) -> None:
    """Save a figure (or the figure of an axes) as PNG and close it (a pyplot figure is
    closed in pyplot too; the backend in use is left as it is). A figure without a layout
    engine (one made by pyplot) is laid out tight first."""
    fig = fig_or_ax.figure if hasattr(fig_or_ax, "figure") and not hasattr(fig_or_ax, "savefig") \
        else fig_or_ax
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    fig.savefig(path, dpi=130)
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)
