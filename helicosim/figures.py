"""Figures for files: a matplotlib :class:`~matplotlib.figure.Figure` and its axes, drawn by the
Agg renderer when saved, without :mod:`matplotlib.pyplot`.

pyplot is matplotlib's interactive state machine: its import selects and loads a backend
and its figure managers (0.05 to 0.1 s of CPU a process beyond ``matplotlib.figure``, as
measured for the sweep summary), and it holds every figure it made until it is closed. A
``Figure`` made directly is an ordinary object, freed with its last reference, and
``Figure.savefig`` renders a PNG on the same Agg canvas as pyplot's ``Agg`` backend: the
same pixels and the same bytes. :func:`save` lays a figure out and writes it, drawn once.
"""

from __future__ import annotations

from typing import Any


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None, **kw: Any):
    """``(figure, axes)`` as ``pyplot.subplots(nrows, ncols, figsize=..., **kw)`` returns
    them (``sharex``, ``squeeze``, ``height_ratios``, ...), on no pyplot state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415 (lazy: matplotlib, only where a figure is drawn)
    from matplotlib.figure import Figure  # noqa: PLC0415 (lazy: as above)

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)  # its canvas: the Agg renderer (tight_layout measures text with it)
    return fig, fig.subplots(nrows, ncols, **kw)


def save(fig, target, *, dpi: float, **kw: Any) -> None:
    """``fig`` laid out tight and saved as PNG to ``target`` (a path or a binary file;
    ``**kw``: ``Figure.savefig``'s, e.g. ``metadata``).

    ``Figure.tight_layout`` places the axes once and leaves a placeholder layout engine on
    the figure, for which ``savefig`` would draw the whole figure once more before it
    renders it (to lay it out again, which nothing here asks for): the engine is dropped
    first, the same pixels and bytes for one draw less (a sweep summary's two figures: 0.40
    to 0.34 s of CPU, measured)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
    fig.savefig(target, dpi=dpi, format="png", **kw)
